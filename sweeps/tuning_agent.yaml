# Re-tuning the agent defaults that were chosen on the paper90 grid (issue 11, item 3): each
# case changes one CurriculumConfig setting from its default, trained on agent seeds 0-2.
# The default family is the multi-seed sweep's agents (sweeps/multiseed.yaml, the same
# seeds and code). benchmarks/tuning/agents.py compares them on random starts from the
# validation seeds 11-13 (never paper90, never MuJoCo): results/tuning/agent_defaults.json.
# The rule, fixed before the runs: a variant replaces the default when, through the default
# loop with perfect readings under the default reality, its success rate (mean over agent and
# validation seeds) is not lower and its mean MAE X and MAE θ are both lower.
#   mowerlib sweep sweeps/tuning_agent.yaml --out results/sweeps/tuning_agent
name: tuning_agent
stages: [agent]
grid:
  seed: [0, 1, 2]
  cases:
    - {variant: tau-0.005, set: {dqn.tau: 0.005}}
    - {variant: last-weights, set: {select_best_policy: false}}
    - {variant: perturbed-readings, set: {perturb_readings: true}}
    - {variant: paper-box, set: {start_x_m: null, start_y_m: null, start_theta_deg: null}}
    - {variant: no-lr-decay, set: {dqn.final_learning_rate: 0.001}}
resources: {agent: 1}
max_retries: 1
