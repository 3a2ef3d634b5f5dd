# Smoke campaign: 60 short runs (4 s each) over both plants, every controller, two seeds.
# A few seconds on the embedded cluster:  campaign run flutter_campaign/campaigns/smoke.yaml
name: smoke
description: >
  A few dozen short runs that touch every factor form (constant, grid, Latin hypercube),
  both plants, a speed ramp, a stores release and every controller.
duration: 4.0            # simulated seconds per run
replicates: 2            # seeds 0 and 1; every controller sees the same noise per seed
controllers: [open_loop, fixed_gain, adaptive, indirect, lqg]

studies:
  # Below and above the flutter speed, nominal plant. lqg is not defined on the reduced
  # plant: the expansion leaves it out and says so.
  - name: reduced-speeds
    plant: reduced
    factors:
      speed_ratio: {values: [0.95, 1.3]}

  # Plant-parameter errors within the paper's +/-30 %, and the forgetting factor, drawn
  # from a Latin hypercube; the two controllers whose gains the errors mismatch.
  - name: reduced-errors
    plant: reduced
    controllers: [fixed_gain, adaptive]
    sampling: {method: lhs, samples: 4, seed: 11}
    factors:
      speed_ratio: 1.3
      variation_frequency: {range: [-0.3, 0.3]}
      variation_damping: {range: [-0.3, 0.3]}
      variation_gain: {range: [-0.3, 0.3]}
      beta: {range: [0.98, 0.99]}

  # Paper test case 3, shortened: 0.95 Vf with stores, released at 2 s (the unloaded wing
  # is then at 1.19 of its flutter speed); the STR adapts from the start.
  - name: reduced-release
    plant: reduced
    factors:
      speed_ratio: 0.95
      release_time: 2.0
      adaptive_onset_speed_ratio: 0.0

  # Full-order plant, configurations 1 and 2, a fast ramp 0.9 -> 1.3 Vf; the adaptive
  # controllers switch on at V = Vf (t = 1 s).
  - name: full-order-ramp
    plant: full_order
    factors:
      configuration: {values: [1, 2]}
      speed_profile: ramp
      ramp_start_ratio: 0.9
      ramp_end_ratio: 1.3
      ramp_duration: 4.0
