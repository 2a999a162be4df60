# @package _global_
# Seed 003's scale, for a GPU: 1600 frames (data=paper), ~3.2 M patches per epoch for the local
# detector, 15 epochs. python train.py model=local_patch experiment=paper_gpu
defaults:
  - override /trainer: gpu
trainer:
  max_epochs: 15
  max_time: null
datamodule:
  train_batches: 25000     # x 128 patches = 3.2 M per epoch (local); crops: 25000 x 8
  num_workers: 8
