# Named scenarios for python -m stack.run_clutter (--scenario-name NAME). Each entry overrides
# the defaults of systems/scenario.py, where every field is documented.

# Dense clutter, the paper's protocol: 10 household objects dumped from a box.
default:
  random_seed: 0

# A short round for smoke tests: 3 objects.
smoke:
  random_seed: 0
  objects:
    count: 3
  max_sim_time: 60.0

# The VGN/GIGA "pile" protocol, for comparison with their published single-view numbers:
# 5 objects dumped from a box that is then removed; a round ends when the table is clear,
# at the first observation without a grasp, or after 2 failed attempts in a row.
pile:
  protocol: pile
  random_seed: 0
  objects:
    count: 5
  planner:
    max_consecutive_failures: 2
    max_empty_observations: 1
    max_attempts_factor: 4.0
  max_sim_time: 240.0

# Isolated objects (python -m stack.run_isolated): one object per round, in each of its
# configurations; at most 2 attempts at it.
isolated:
  protocol: isolated
  random_seed: 0
  objects:
    count: 1
  planner:
    max_consecutive_failures: 2
    max_attempts_factor: 2.0
  max_sim_time: 90.0
