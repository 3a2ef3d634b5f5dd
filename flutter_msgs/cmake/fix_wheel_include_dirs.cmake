# Rewrites INTERFACE_INCLUDE_DIRECTORIES of imported targets that list directories which do
# not exist here (the wheel build machine's Python and numpy include paths) to the include
# directories of the Python interpreter doing this build.
#
# Without this, the generate step fails: CMake refuses imported targets whose include
# directories do not exist.

function(_flutter_msgs_python_include_dirs out_var)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
  set(${out_var} "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}" PARENT_SCOPE)
endfunction()

function(_flutter_msgs_fix_target target replacement)
  get_target_property(imported ${target} IMPORTED)
  if(NOT imported)
    return()
  endif()
  get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT dirs)
    return()
  endif()
  set(fixed "")
  set(changed FALSE)
  foreach(dir IN LISTS dirs)
    if(NOT dir MATCHES "^\\$<" AND NOT EXISTS "${dir}")
      set(changed TRUE)
    else()
      list(APPEND fixed "${dir}")
    endif()
  endforeach()
  if(changed)
    list(APPEND fixed ${replacement})
    list(REMOVE_DUPLICATES fixed)
    set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${fixed}")
    message(STATUS "flutter_msgs: replaced missing include directories of ${target}")
  endif()
endfunction()

function(flutter_msgs_fix_wheel_include_dirs)
  _flutter_msgs_python_include_dirs(replacement)
  # Imported targets are directory-scoped: collect those visible here.
  get_property(targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(target IN LISTS targets)
    _flutter_msgs_fix_target(${target} "${replacement}")
  endforeach()
endfunction()
