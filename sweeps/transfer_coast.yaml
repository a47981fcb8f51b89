# Transfer of the command-aware agents trained coasting at the line (sweeps/coast_at_line.yaml),
# reported once after the rule chose them for the plain loop
# (benchmarks/tuning/RULES.md "Coasting at the line", results/tuning/coast_at_line.json): the five seeds'
# agents trained through the reality model with the last command beside the readings, coasting
# at the line (sweeps/coast_at_line.yaml; agent_from_sweep), each with the five-seed sweep's field
# detector of its seed (from_sweep), on the 90 paper trials in both worlds, as
# sweeps/transfer.yaml runs the paper-simulator agents: the DDQN through the default loop
# (no latency compensation: the agent acts through the latency itself) and through the
# paper's plain loop. The P-controller's rows on the same trials are results/transfer's
# (the same seeds, trials and placements). Nothing is tuned on it.
#   mowerlib sweep sweeps/transfer_coast.yaml --out results/transfer_coast
name: transfer_coast
stages: [evaluate, mujoco]
grid:
  seed: [0, 1, 2, 3, 4]
  cases:
    - {controller: ddqn, loop: default}
    - {controller: ddqn, loop: plain}
params:
  evaluate: {from_sweep: results/multiseed, agent_from_sweep: results/sweeps/coast_at_line,
             protocol: paper90, reality: default, style: field}
  mujoco: {from_sweep: results/multiseed, agent_from_sweep: results/sweeps/coast_at_line,
           protocol: paper90, reality: default}
resources: {evaluate: 1, mujoco: 1}
max_retries: 2
aggregate: table1
