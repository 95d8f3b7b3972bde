# python -m train.benchmarl algorithm=mappo task=mjcorridor/cttc
# BenchMARL's config groups (experiment, algorithm, model) come from its package; the
# mjcorridor tasks from task/mjcorridor/ here (mjcorridor/training/benchmarl.py).
defaults:
  - experiment: base_experiment
  - algorithm: ???
  - task: mjcorridor/cttc
  - model: layers/mlp
  - model@critic_model: layers/mlp
  - _self_

seed: 0
# minutes of wall time after which the run stops (a checkpoint is written if
# experiment.checkpoint_at_end): BenchMARL's default experiment is 500 iterations of about
# 47 s each on 2 cores (6.5 hours), so a run stops after 30 minutes unless told otherwise;
# null: run to experiment.max_n_frames
time_limit: 30
# write the trained policy (weights and configs, for load_policy) here
export: null
# torch threads (the collection and training loops are small: one thread is the fastest)
threads: 1

experiment:
  loggers: [csv]   # BenchMARL's default also has wandb, which is not installed here

hydra:
  searchpath:
    - pkg://benchmarl/conf
  run:
    dir: runs/benchmarl/${now:%Y-%m-%d}/${now:%H-%M-%S}
