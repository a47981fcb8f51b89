# Domain randomisation with a latency-aware observation: the curriculum through the reality
# model's actuation (`train_reality: default`), the plant's drive dynamics drawn per episode
# from the preset mujoco-ranges (the nominal MuJoCo mower's step responses widened x2, never
# its docking trials: `train_dynamics`) and the last command sent beside the three readings
# (`observation_commands: 1`). Five seeds, compared with the paper-simulator agents of
# sweeps/multiseed.yaml (and the command-aware agents of sweeps/observation_commands.yaml)
# on random validation starts by benchmarks/tuning/agents.py, under the rule written in
# benchmarks/tuning/RULES.md ("Drive dynamics with the command-aware observation") before
# these runs (results/tuning/dynamics_commands_dynamics.json, dynamics_commands.json).
#   mowerlib sweep sweeps/dynamics_commands.yaml --out results/sweeps/dynamics_commands
name: dynamics_commands
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
params:
  agent: {train_reality: default, set: {observation_commands: 1,
                                        train_dynamics: mujoco-ranges}}
resources: {agent: 1}
max_retries: 1
