_target_: lightning.pytorch.Trainer
_convert_: all
accelerator: cpu
devices: 1
max_epochs: 20
max_time: null             # e.g. "00:00:30:00" (DD:HH:MM:SS): the CPU budget of a run
default_root_dir: ${paths.output_dir}
log_every_n_steps: 10
check_val_every_n_epoch: 1
enable_progress_bar: true
deterministic: false
fast_dev_run: false        # true: one train and one val batch (debug=fast also writes no checkpoint and no export)
