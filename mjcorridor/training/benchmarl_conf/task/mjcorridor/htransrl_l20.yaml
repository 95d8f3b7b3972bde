defaults:
  - mjcorridor_config
  - _self_

# scenario htransrl-l20 (mjcorridor/scenarios.py: route, obstacles, token layout, test mode)
route: null
scenario: htransrl-l20
num_uavs: 12
mode: kinematic
test: false   # set by the scenario
difficulty: 1.0
observation: flat
max_steps: null
