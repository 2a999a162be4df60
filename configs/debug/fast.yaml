# @package _global_
# python train.py debug=fast: one batch of train and val, no checkpoints written.
trainer:
  fast_dev_run: true
export_onnx: false
