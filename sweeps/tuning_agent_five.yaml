# Agent seeds 3-4 for the agent settings of sweeps/tuning_agent.yaml whose three-seed result
# would change a default. Written 2026-12-15, before these runs: the training box's
# three-seed decision (results/tuning/agent_defaults_paper_box.json) was reversed over five
# seeds (results/tuning/training_box_five_agents.json), so from now on a change of an agent
# default needs the rule of sweeps/tuning_agent.yaml to hold over all five agent seeds the
# pipeline trains (the multi-seed sweep's 0-4), compared by benchmarks/tuning/agents.py on
# the same validation starts. Written knowing the three-seed result for no lr decay
# (results/tuning/agent_defaults_no_lr_decay.json, finished just before): by the old rule it
# would replace the decay.
#   mowerlib sweep sweeps/tuning_agent_five.yaml --out results/sweeps/tuning_agent_five
name: tuning_agent_five
stages: [agent]
grid:
  seed: [3, 4]
  cases:
    - {variant: no-lr-decay, set: {dqn.final_learning_rate: 0.001}}
    - {variant: perturbed-readings, set: {perturb_readings: true}}  # added before its runs
resources: {agent: 1}
max_retries: 1
