# python train.py model=local_patch|global_fcn|edge_unet [data=small] [trainer.max_epochs=..]
# Composes and instantiates only; the recipe is edgenet.training.run.
defaults:
  - world: towel           # the world that makes the dataset when it is missing
  - cloth: train
  - camera: kinect_one
  - data: paper            # which dataset (configs/data): paper = 40 configurations x 40 views
  - datamodule: edges
  - model: edge_unet
  - trainer: cpu
  - callbacks: default
  - logger: tensorboard
  - experiment: null
  - hparams_search: null
  - debug: null
  - _self_

seed: 0                    # training seed (patch sampling, init, split)
threads: null              # torch CPU threads (null = torch's default)
data_seed: 0               # the dataset's generation seed
generate: {workers: 2, max_retries: 5}
dataset_dir: data/${data.name}_${cloth.name}_s${data_seed}
ckpt_path: null            # resume: ckpt_path=outputs/train/.../checkpoints/last.ckpt
init_from: null            # fine-tune: start from this checkpoint's weights, new optimiser / budget
export_onnx: true          # write <run>/model.onnx from the best checkpoint
optimized_metric: val/acc  # returned to the sweeper (higher is better)
task_name: train
paths:
  output_dir: ${hydra:runtime.output_dir}

# Shared by training and inference; saved in checkpoints and ONNX metadata.
preprocess:
  gamma: ${world.labels.gamma}          # m: depth filter Z_EE +- gamma (paper gives no value)
  canny_low: ${world.labels.canny.low}
  canny_high: ${world.labels.canny.high}
  canny_aperture: ${world.labels.canny.aperture}
  background: 1.0                       # input value of pixels outside the band
  crop_multiple: 32
  crop_margin: 8

hydra:
  run:
    dir: outputs/${task_name}/${model.net.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/${model.net.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
