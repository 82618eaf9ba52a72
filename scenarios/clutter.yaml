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
