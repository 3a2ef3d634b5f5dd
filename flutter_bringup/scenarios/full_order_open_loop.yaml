# Full-order validation (paper Section III, Fig. 4): the open-loop plant at a constant 1.3 Vf,
# configuration 1. The STR stays in open_loop (u = 0) and the supervisor never switches it
# (adaptive_onset_speed_ratio: 0), so the flutter mode grows from the gust and sensor noise;
# 4 s show the onset (|y| passes 10 g after 2-4 s) before the numbers become absurd. The run
# is meant to diverge (expect: diverged): the plant stopping at its structural limit is then
# the expected verdict (runner exit 0); a run that stays stable is the failure.
# The STR's design values are only recorded (the analysis reads lambda' and the actuator
# limit from them); they are those of full_order_constant.yaml: design_model(1), lambda' =
# 3 |b0|. Configurations 2 and 3: override plant.configuration and the design_* values
# (python -m flutter_bringup.full_order_campaign does it for all three).
name: full_order_open_loop
description: Full-order plant, configuration 1, open loop at constant 1.3 Vf (paper Fig. 4)
duration: 4.0
expect: diverged
lockstep: true
seed: 1
namespace: /flutter
nodes:
  plant:
    realtime_priority: 80  # SCHED_FIFO: the control path before telemetry
    package: flutter_plant_node
    executable: plant
    parameters:
      plant_model: full_order
      configuration: 1
      speed_profile: constant
      speed_ratio: 1.3
  str:
    realtime_priority: 80  # SCHED_FIFO: the control path before telemetry
    package: flutter_str_node
    executable: str
    parameters:
      mode: open_loop
      design_a1: -1.9354307062615919
      design_a2: 1.0031580454938247
      design_b0: 0.24380920979997142
      design_b1: -0.21544590262958668
      lambda_prime: 0.7314276293999143
  supervisor:
    package: flutter_supervisor
    executable: supervisor
    parameters:
      adaptive_onset_speed_ratio: 0.0
  recorder:
    package: flutter_recorder
    executable: recorder
    parameters: {}
