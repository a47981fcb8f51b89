# The coasting recipe (sweeps/coast_at_line.yaml) with its slowest speed 0.03 m/s in place of
# 0.05: the action table's speeds 0.03, 0.1, 0.2 m/s (21 actions, a third of them at the
# slowest speed, as in the default table) and the docking bonus only for a rest at most 1.2
# cm past the line. Five seeds, compared with the coasting agents through the paper's plain
# loop by benchmarks/tuning/agents.py under the rule written in benchmarks/tuning/RULES.md
# ("The slowest speed in place of 0.05 m/s") before these runs
# (results/tuning/slow_speed_three.json).
#   mowerlib sweep sweeps/slow_speed_three.yaml --out results/sweeps/slow_speed_three
name: slow_speed_three
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
params:
  agent: {train_reality: default, set: {observation_commands: 1, coast_at_line: true,
                                        dock_y_tolerance_m: 0.012,
                                        speeds_m_s: [0.03, 0.1, 0.2]}}
resources: {agent: 1}
max_retries: 1
