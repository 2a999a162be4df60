# @package _global_
# python train.py debug=fast: one batch of train and val, no checkpoints written (Lightning's
# fast_dev_run alone still wrote last.ckpt through save_last), no export.
trainer:
  fast_dev_run: true
callbacks:
  model_checkpoint: null
export_onnx: false
