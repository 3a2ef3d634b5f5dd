cmake_minimum_required(VERSION 3.16)
project(flutter_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Authentication.msg"
  "msg/ModalSensorSample.msg"
  "msg/AileronCommand.msg"
  "msg/StrState.msg"
  "msg/FlightCondition.msg"
  "msg/StoresReleaseEvent.msg"
  "msg/SupervisorEvent.msg"
  "msg/SupervisorStatus.msg"
  "msg/PlantStatus.msg"
  "msg/StructuralState.msg"
  "srv/ReleaseStores.srv"
  "srv/SetControllerMode.srv"
  DEPENDENCIES builtin_interfaces std_msgs
)

# The ROS 2 wheels' exported CMake targets carry include paths of the machine that built
# them (its Python and numpy headers). Point them at this interpreter's instead.
include(cmake/fix_wheel_include_dirs.cmake)
flutter_msgs_fix_wheel_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
