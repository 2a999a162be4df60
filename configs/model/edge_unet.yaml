# @package _global_
# The project's own model: one light encoder-decoder pass labels all edge pixels.
model:
  _target_: edgenet.lit.EdgeUNetModule
  _convert_: all
  net: {name: edge_unet, widths: [16, 32, 64, 96], context_dilations: [2, 4]}
  optimizer: {name: adam, lr: 2.0e-3, weight_decay: 0.0}
  scheduler: null          # or {name: plateau, factor: 0.3, patience: 2} / {name: cosine, T_max: 20}
  ema_decay: null          # or e.g. 0.997: validate, choose and export an exponential moving average of the weights
  preprocess: ${preprocess}
  panels: 2
datamodule:
  mode: crops
  crop: 160
  batch_size: 8
  train_batches: 100
  with_edges: true
