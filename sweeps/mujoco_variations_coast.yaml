# The physics variations of sweeps/mujoco_variations.yaml with the command-aware agents
# trained coasting at the line (sweeps/coast_at_line.yaml; agent_from_sweep) through the
# paper's plain loop, the loop the rule chose them for (benchmarks/tuning/RULES.md, "Coasting
# at the line"), the same 90 paper trials, committed MuJoCo detector and default reality. The
# aggregate is Table I over the seeds per variation. Reported once; nothing is tuned on it.
#   mowerlib sweep sweeps/mujoco_variations_coast.yaml --out results/mujoco/variations_coast
name: mujoco_variations_coast
stages: [mujoco]
grid:
  seed: [0, 1, 2, 3, 4]
  variation: [low_friction, heavy, slope, bumps, wheel_asymmetry, motor_lag]
params:
  mujoco: {agent_from_sweep: results/sweeps/coast_at_line, protocol: paper90,
           reality: default, loop: plain}
resources: {mujoco: 1}
max_retries: 2
aggregate: table1
