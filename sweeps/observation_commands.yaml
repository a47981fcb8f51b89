# The curriculum through the reality model's actuation (latency, gain error, noise, deadband:
# `train_reality: default`) with the last command sent beside the three readings
# (`CurriculumConfig.observation_commands` = 1: with one period of latency it is the command
# in flight, which three readings do not show). Five seeds, compared with the paper-simulator
# agents of sweeps/multiseed.yaml (and the reality-only agents of sweeps/train_reality.yaml)
# on random validation starts by benchmarks/tuning/agents.py, under the rule written in
# benchmarks/tuning/RULES.md before these runs (results/tuning/observation_commands.json).
#   mowerlib sweep sweeps/observation_commands.yaml --out results/sweeps/observation_commands
name: observation_commands
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
params:
  agent: {train_reality: default, set: {observation_commands: 1}}
resources: {agent: 1}
max_retries: 1
