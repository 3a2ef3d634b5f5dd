# Speed ramp 0.9 -> 1.3 Vf over 20 s, then hold (paper test case 2, and Fig. 3's protocol):
# fixed gains until V = Vf, then the supervisor switches the STR to adaptive.
name: speed_ramp
description: Slowly varying parameters, ramp 0.9 -> 1.3 Vf over 20 s (paper test case 2)
duration: 40.0
lockstep: true
seed: 1
namespace: /flutter
nodes:
  plant:
    realtime_priority: 80  # SCHED_FIFO: the control path before telemetry
    package: flutter_plant_node
    executable: plant
    parameters:
      speed_profile: ramp
      ramp_start_ratio: 0.9
      ramp_end_ratio: 1.3
      ramp_duration: 20.0
      ramp_start_time: 0.0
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
