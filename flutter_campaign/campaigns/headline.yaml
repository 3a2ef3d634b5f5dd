# Headline flight-envelope campaign: 180 000 runs over the reduced-order plant and the three
# full-order stores configurations. Sized for the batch seam (the default simulator): about
# 21 CPU-minutes of simulation, 12 of them the 4 800 lqg runs, which run on the scalar path;
# about 13 min on 2 free cores with the campaign's overhead. On the scalar seam it is about 5
# CPU-hours (flutter_campaign/README.md, "Throughput"). Count and check it with
#   campaign check flutter_campaign/campaigns/headline.yaml
name: headline
description: >
  Stability and performance of the fixed-gain GMV law, the STR and the indirect adaptive
  controller (and the LQG reference on the full-order plant) over the flight envelope:
  speed, stores release, plant-parameter errors, noise levels and the STR's tuning.
duration: 30.0
replicates: 4
controllers: [open_loop, fixed_gain, adaptive, indirect, lqg]

studies:
  # Constant speed from 0.8 to 1.4 Vf; the paper's +/-30 % on all three modal parameters;
  # gust and sensor noise over three decades around the default 5e-8; beta and lambda'.
  # 6000 samples x 4 controllers x 4 seeds = 96 000 runs.
  - name: reduced-envelope
    plant: reduced
    controllers: [open_loop, fixed_gain, adaptive, indirect]
    sampling: {method: lhs, samples: 6000, seed: 2026}
    factors:
      speed_ratio: {range: [0.8, 1.4]}
      variation_frequency: {range: [-0.3, 0.3]}
      variation_damping: {range: [-0.3, 0.3]}
      variation_gain: {range: [-0.3, 0.3]}
      gust_intensity: {range: [1.0e-9, 1.0e-6], scale: log}
      sensor_noise_intensity: {range: [1.0e-9, 1.0e-6], scale: log}
      beta: {range: [0.97, 0.995]}
      lambda_prime: {range: [0.15, 0.6]}

  # Paper test cases 2 and 3 combined: a ramp from 0.9 Vf through the flutter speed (the
  # adaptive controllers switch on at V = Vf), then the stores released at a sampled time;
  # each P0 choice. 3 x 1500 samples x 3 controllers x 4 seeds = 54 000 runs.
  - name: reduced-ramp-release
    plant: reduced
    duration: 40.0
    controllers: [fixed_gain, adaptive, indirect]
    sampling: {method: lhs, samples: 1500, seed: 2027}
    factors:
      speed_profile: ramp
      ramp_start_ratio: 0.9
      ramp_end_ratio: {range: [1.0, 1.3]}
      ramp_duration: 20.0
      release_time: {range: [10.0, 30.0]}
      variation_frequency: {range: [-0.3, 0.3]}
      variation_damping: {range: [-0.3, 0.3]}
      variation_gain: {range: [-0.3, 0.3]}
      p0_choice: {values: [steady_state, appendix, diagonal]}

  # Full-order plant, configurations 1-3: ramp from 0.9 Vf to a sampled top speed, a
  # flutter-speed error of +/-10 %, beta. Default noise, so that the LQG reference is
  # designed once per configuration and worker. 3 x 400 x 5 controllers x 4 = 24 000 runs.
  - name: full-order-ramp
    plant: full_order
    duration: 40.0
    sampling: {method: lhs, samples: 400, seed: 2028}
    factors:
      configuration: {values: [1, 2, 3]}
      speed_profile: ramp
      ramp_start_ratio: 0.9
      ramp_end_ratio: {range: [1.1, 1.3]}
      ramp_duration: 20.0
      flutter_speed_error: {range: [-0.1, 0.1]}
      beta: {range: [0.97, 0.995]}

  # Full-order stores release (configuration 2 becomes 3, the only configuration with a
  # release model) at a sampled speed and time; the LQG reference has no gains for the
  # released wing. 500 x 3 controllers x 4 seeds = 6000 runs.
  - name: full-order-release
    plant: full_order
    duration: 40.0
    controllers: [fixed_gain, adaptive, indirect]
    sampling: {method: lhs, samples: 500, seed: 2029}
    factors:
      configuration: 2
      speed_ratio: {range: [0.9, 1.2]}
      release_time: {range: [5.0, 25.0]}
      flutter_speed_error: {range: [-0.1, 0.1]}
      adaptive_onset_speed_ratio: 0.0
