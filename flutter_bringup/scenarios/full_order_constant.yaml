# Full-order validation (paper Section III, Figs. 5 and 6): constant 1.3 Vf, configuration 1.
# The STR adapts from the first sample, as in the study (docs/full-order-results.md): at
# 1.3 Vf the fixed law designed at Vf is unstable (spectral radius 1.15 on configuration 1), and starting on it
# until the supervisor's switch at sample 50 let y grow to 0.23 g rms and saturate the STR
# into divergence (configurations 1 and 3). Open loop (Fig. 4): full_order_open_loop.yaml.
# The plant is the typical section with unsteady aerodynamics, actuator, sensor roll-off,
# washout and the blended flutter-mode sensor (docs/full-order-model.md). The STR's design
# model is the second-order model identified from it at Vf (flutter_core.full_order.
# design_model(1)); lambda = 3 (lambda' = 3 |b0|), the smallest value stable on the full
# model at 0.9 and 1.0 Vf (docs/full-order-results.md). Configurations 2 and 3: override
# plant.configuration, design_* with flutter_core.full_order.design_model(k) and
# lambda_prime = 3 |b0| (as tests/test_full_order_graph.py does); the STR holds all three.
name: full_order_constant
description: Full-order plant, configuration 1, constant 1.3 Vf (paper Figs. 5 and 6)
duration: 60.0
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
      mode: adaptive
      design_a1: -1.9354307062615919
      design_a2: 1.0031580454938247
      design_b0: 0.24380920979997142
      design_b1: -0.21544590262958668
      lambda_prime: 0.7314276293999143
  supervisor:
    package: flutter_supervisor
    executable: supervisor
    parameters:
      adaptive_onset_speed_ratio: 1.0
  recorder:
    package: flutter_recorder
    executable: recorder
    parameters: {}
