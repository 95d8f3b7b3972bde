defaults:
  - mjcorridor_config
  - _self_

# random 4-corridor routes (corridor types and shapes drawn per episode)
route: "4"
scenario: null
num_uavs: 5
mode: kinematic
test: false
difficulty: 1.0
observation: flat
max_steps: null
