# MuJoCo physics the agents never saw (issue 26's suite): each of the five seeds' agents, as
# the MuJoCo five-seed sweep trained them (from_sweep: its finished agent stages, not
# trained again), on the 90 paper trials in MuJoCo through the vision loop with the
# committed MuJoCo detector and the default reality, once per variation of
# mowerlib.world.mujoco.variations (the values are stated there). The aggregate is Table I
# over the seeds per variation (summary.json's `groups`). Reported once; nothing is tuned on it.
#   mowerlib sweep sweeps/mujoco_multiseed.yaml --out results/mujoco/multiseed   (first)
#   mowerlib sweep sweeps/mujoco_variations.yaml --out results/mujoco/variations
name: mujoco_variations
stages: [mujoco]
grid:
  seed: [0, 1, 2, 3, 4]
  variation: [low_friction, heavy, slope, bumps, wheel_asymmetry, motor_lag]
params:
  mujoco: {from_sweep: results/mujoco/multiseed, protocol: paper90, reality: default}
resources: {mujoco: 1}
max_retries: 2
aggregate: table1
