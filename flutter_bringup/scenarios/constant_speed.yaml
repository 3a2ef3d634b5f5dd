# Level flight at a constant speed above flutter (paper test case 1). Override the speed with
#   --set plant.speed_ratio=1.0
name: constant_speed
description: Constant parameters, 1.3 Vf (paper test case 1)
duration: 30.0
lockstep: true
seed: 1
namespace: /flutter
nodes:
  plant:
    realtime_priority: 80  # SCHED_FIFO: the control path before telemetry
    package: flutter_plant_node
    executable: plant
    parameters:
      speed_profile: constant
      speed_ratio: 1.3
  str:
    realtime_priority: 80  # SCHED_FIFO: the control path before telemetry
    package: flutter_str_node
    executable: str
    parameters:
      mode: fixed_gain
  supervisor:
    package: flutter_supervisor
    executable: supervisor
    parameters:
      adaptive_onset_speed_ratio: 1.0
  recorder:
    package: flutter_recorder
    executable: recorder
    parameters: {}
