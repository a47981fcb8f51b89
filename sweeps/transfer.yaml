# Transfer, reported once (issue 26): the five seeds' agents and field detectors as the
# five-seed sweep made them (from_sweep: its finished agent and detector stages, not made
# again), each on the 90 paper trials in both worlds — the kinematic closed loop (field
# detector, default reality) and MuJoCo (the committed MuJoCo detector, default reality,
# flat ground) — as three controllers on the same trials: the DDQN through the default
# loop, the P-controller through the default loop, and the DDQN through the paper's plain
# loop (ControlConfig.plain). The aggregate is Table I over the seeds per controller and
# world (summary.json's `worlds.{kinematic,mujoco}.groups`). Nothing is tuned on it.
#   mowerlib sweep sweeps/multiseed.yaml --out results/multiseed   (first)
#   mowerlib sweep sweeps/transfer.yaml --out results/transfer
name: transfer
stages: [evaluate, mujoco]
grid:
  seed: [0, 1, 2, 3, 4]
  cases:
    - {controller: ddqn, loop: default}
    - {controller: p-controller, loop: default}
    - {controller: ddqn, loop: plain}
params:
  evaluate: {from_sweep: results/multiseed, protocol: paper90, reality: default, style: field}
  mujoco: {from_sweep: results/multiseed, protocol: paper90, reality: default}
resources: {evaluate: 1, mujoco: 1}
max_retries: 2
aggregate: table1
