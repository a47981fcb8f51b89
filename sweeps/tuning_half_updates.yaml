# Half the Double DQN updates (issue 25): 512 sub-envs instead of 256, one update per vector
# step as before, so one update per 512 env steps; the validation every 125 vector steps
# keeps its cadence in env steps (64,000). Agent seeds 0-4. The rule, written before these
# runs (benchmarks/tuning/RULES.md, "Half the updates"): the variant replaces the default
# when, through the default loop with perfect readings under the default reality on
# validation seeds 11-13 x 100 random starts, its success rate is not lower and its MAE X
# and MAE θ are each at most 5 % above the default's (means over agent and validation
# seeds), compared by benchmarks/tuning/agents.py against the multi-seed sweep's agents.
#   mowerlib sweep sweeps/tuning_half_updates.yaml --out results/sweeps/tuning_half_updates
name: tuning_half_updates
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
  cases:
    - {variant: 512-envs, set: {num_envs: 512, validation_every: 125}}
resources: {agent: 1}
max_retries: 1
