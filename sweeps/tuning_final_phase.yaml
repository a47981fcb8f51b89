# A final curriculum phase of half the budget (3M env steps instead of 6M, the learning-rate
# decay over those 3M), agent seeds 0-4: the curriculum's largest cost (issue 25). The rule,
# written before these runs (benchmarks/tuning/RULES.md, "A shorter final phase"): the
# variant replaces the default when, through the default loop with perfect readings under
# the default reality on validation seeds 11-13 x 100 random starts, its success rate is not
# lower and its MAE X and MAE θ are each at most 5 % above the default's (means over agent
# and validation seeds), compared by benchmarks/tuning/agents.py against the multi-seed
# sweep's agents.
#   mowerlib sweep sweeps/tuning_final_phase.yaml --out results/sweeps/tuning_final_phase
name: tuning_final_phase
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
  cases:
    - {variant: final-3M, set: {phase_max_env_steps: [2500000, 2500000, 2500000, 3000000]}}
resources: {agent: 1}
max_retries: 1
