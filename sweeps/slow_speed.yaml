# The coasting recipe (sweeps/coast_at_line.yaml) with a slower slowest speed: the action
# table's speeds 0.03, 0.05, 0.1, 0.2 m/s (28 actions) and the docking bonus only for a rest
# at most 1.2 cm past the line (two periods at 0.03 m/s: the plain stop rule's floor at it).
# Five seeds, compared with the coasting agents through the paper's plain loop by
# benchmarks/tuning/agents.py under the rule written in benchmarks/tuning/RULES.md ("A slower
# slowest speed") before these runs (results/tuning/slow_speed.json).
#   mowerlib sweep sweeps/slow_speed.yaml --out results/sweeps/slow_speed
name: slow_speed
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
params:
  agent: {train_reality: default, set: {observation_commands: 1, coast_at_line: true,
                                        dock_y_tolerance_m: 0.012,
                                        speeds_m_s: [0.03, 0.05, 0.1, 0.2]}}
resources: {agent: 1}
max_retries: 1
