# @package _global_
# Seed 003 Fig. 9 local detector on 50x50 patches, Eq. 1 loss.
model:
  _target_: edgenet.lit.LocalPatchModule
  _convert_: all
  net: {name: local_patch, patch: 50, widths: [32, 64, 128], hidden: 500}
  optimizer: {name: adam, lr: 1.0e-3, weight_decay: 0.0}
  scheduler: null          # or {name: plateau, factor: 0.3, patience: 2} / {name: cosine, T_max: 20}
  ema_decay: null          # or e.g. 0.997: validate, choose and export an exponential moving average of the weights
  preprocess: ${preprocess}
  panels: 1
datamodule:
  mode: patches
  batch_size: 128          # class-balanced: half physical, half non-physical
  train_batches: 200
