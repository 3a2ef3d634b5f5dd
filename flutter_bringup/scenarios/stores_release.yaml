# Default scenario: level flight at 1.3 Vf, stores released at t = 10 s.
# The STR starts with fixed gains; the supervisor switches it to adaptive at once (V >= Vf),
# then commands the stores release, which changes the plant abruptly and starts the STR's
# beta schedule (beta_p = 1 - 1/(p+1), restored to nominal).
name: stores_release
description: Stores release at 1.3 Vf (paper test case 3)
duration: 30.0        # simulated time [s]
lockstep: true        # advance on each command; /clock; use_sim_time
seed: 1
namespace: /flutter
nodes:
  plant:
    realtime_priority: 80  # SCHED_FIFO: the control path before telemetry
    package: flutter_plant_node
    executable: plant
    parameters:
      sample_rate: 100.0
      speed_profile: constant
      speed_ratio: 1.3
      loss_action: hold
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
      stores_release_time: 10.0
      adaptive_onset_speed_ratio: 1.0
  recorder:
    package: flutter_recorder
    executable: recorder
    parameters: {}
