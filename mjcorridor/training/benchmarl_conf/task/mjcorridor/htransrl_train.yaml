defaults:
  - mjcorridor_config
  - _self_

# scenario htransrl-train (mjcorridor/scenarios.py: route, obstacles, token layout, test mode)
route: null
scenario: htransrl-train
num_uavs: 9
mode: kinematic
test: false   # set by the scenario
difficulty: 1.0
observation: flat
max_steps: null
