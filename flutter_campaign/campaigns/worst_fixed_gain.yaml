# Worst-case search: the fixed-gain GMV law (designed at V = Vf for the nominal plant) on the
# reduced plant, over speed and the paper's +/-30 % plant-parameter errors. Criterion J/J*,
# the mean over two noise seeds; differential evolution (one engine call per generation of
# 40 candidates x 2 seeds) vs Latin-hypercube Monte Carlo with the same simulations.
#   campaign worst flutter_campaign/campaigns/worst_fixed_gain.yaml --workers 2
# About 1 min on 2 workers (2 x 2000 runs of 10 s). docs/worst-case.md has the results.
name: worst-fixed-gain
description: Highest J/J* of the fixed-gain law over speed and +/-30 % plant errors.
plant: reduced
controller: fixed_gain
criterion: cost_ratio          # cost_ratio | stability_margin | rms_y | max_abs_u
aggregate: mean                # over the seeds: mean | worst (default per criterion)
seeds: [0, 1]                  # every candidate runs every seed (common random numbers)
duration: 10.0                 # s per run
box:
  speed_ratio: [0.9, 1.4]
  variation_frequency: [-0.3, 0.3]
  variation_damping: [-0.3, 0.3]
  variation_gain: [-0.3, 0.3]
fixed: {}                      # every other factor takes its default
budget: 2000                   # simulations: 25 populations of 40 candidates x 2 seeds
de: {popsize: 10, seed: 1}
monte_carlo: {method: lhs, seed: 2}
