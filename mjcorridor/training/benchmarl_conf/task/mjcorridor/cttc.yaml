defaults:
  - mjcorridor_config
  - _self_

# route cttc with training-mode lengths (test: true for the paper's test lengths)
route: cttc
scenario: null
num_uavs: 5
mode: kinematic
test: false
difficulty: 1.0
# flat: one vector per UAV (MLP); set: own state + token set (Deepsets)
observation: flat
# BenchMARL's evaluation rollout length (null: the env's t_max, 1000 steps)
max_steps: null
