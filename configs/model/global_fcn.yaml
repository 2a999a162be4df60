# @package _global_
# Seed 003 Fig. 10 global detector: residual encoder-decoder, 9 side outputs, K = 3, Eq. 2-4.
model:
  _target_: edgenet.lit.GlobalFCNModule
  _convert_: all
  net: {name: global_fcn, widths: [16, 32, 64, 128, 128]}
  optimizer: {name: adam, lr: 1.0e-3, weight_decay: 0.0}
  scheduler: null          # or {name: plateau, factor: 0.3, patience: 2} / {name: cosine, T_max: 20}
  ema_decay: null          # or e.g. 0.997: validate, choose and export an exponential moving average of the weights
  preprocess: ${preprocess}
  lam: 1.0                 # Eq. 4 lambda (paper: 1)
  epsilon: null            # Eq. 2 epsilon; null = measured from the training labels
  panels: 2
datamodule:
  mode: crops
  crop: 160
  batch_size: 8
  train_batches: 100
