# The physics variations of sweeps/mujoco_variations.yaml with the command-aware agents
# (sweeps/observation_commands.yaml: trained through the reality model with the last command
# beside the readings; agent_from_sweep) through the default loop (no latency compensation
# for them), the same 90 paper trials, committed MuJoCo detector and default reality. The
# aggregate is Table I over the seeds per variation. Reported once; nothing is tuned on it.
#   mowerlib sweep sweeps/mujoco_variations_commands.yaml --out results/mujoco/variations_commands
name: mujoco_variations_commands
stages: [mujoco]
grid:
  seed: [0, 1, 2, 3, 4]
  variation: [low_friction, heavy, slope, bumps, wheel_asymmetry, motor_lag]
params:
  mujoco: {agent_from_sweep: results/sweeps/observation_commands, protocol: paper90,
           reality: default}
resources: {mujoco: 1}
max_retries: 2
aggregate: table1
