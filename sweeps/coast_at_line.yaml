# The command-aware recipe (sweeps/observation_commands.yaml: train_reality default, the last
# command beside the readings) with the paper's stop rule in training: an episode that
# reaches the line ends where the mower comes to rest, the command in flight executed
# (coast_at_line), and the docking bonus only for a rest at most 2 cm past the line
# (dock_y_tolerance_m). Five seeds, compared with the command-aware agents through the
# paper's plain loop by benchmarks/tuning/agents.py under the rule written in
# benchmarks/tuning/RULES.md ("Coasting at the line") before these runs
# (results/tuning/coast_at_line.json).
#   mowerlib sweep sweeps/coast_at_line.yaml --out results/sweeps/coast_at_line
name: coast_at_line
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
params:
  agent: {train_reality: default, set: {observation_commands: 1, coast_at_line: true,
                                        dock_y_tolerance_m: 0.02}}
resources: {agent: 1}
max_retries: 1
