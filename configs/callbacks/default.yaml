model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "best-{epoch:02d}"
  monitor: val/acc
  mode: max
  save_last: true
  save_top_k: 1
  auto_insert_metric_name: false
progress:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 10
