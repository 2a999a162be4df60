# @package _global_
# python train.py -m hparams_search=optuna [model=...]: maximise val/acc (training towel's
# validation configurations only) over the learning rate and batch size.
defaults:
  - override /hydra/sweeper: optuna
optimized_metric: val/acc
hydra:
  mode: MULTIRUN
  sweeper:
    _target_: hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper
    storage: null          # in memory
    study_name: edges
    n_jobs: 1
    direction: maximize
    n_trials: 8
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: ${seed}
      n_startup_trials: 4
    params:
      model.optimizer.lr: interval(1e-4, 1e-2)
      datamodule.batch_size: choice(4, 8, 16)
