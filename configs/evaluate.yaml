# python evaluate.py [models.own=...] [test.configurations=...]
# Perception (seed 003 Table 3) on unseen cloths a-d, from exported ONNX models.
defaults:
  - world: towel
  - camera: kinect_one
  - data: test
  - cloth@cloths.a: a
  - cloth@cloths.b: b
  - cloth@cloths.c: c
  - cloth@cloths.d: d
  - _self_

test_seed: 1000            # seed list of the evaluation frames (training data uses data_seed 0)
test_dir: data/${data.name}_{cloth}_s${test_seed}   # {cloth} is filled per cloth
generate: {workers: 2, max_retries: 5}
test_configurations: null # read only the first n configurations of each test set (quick looks)
models:                    # ONNX exports (train.py writes <run>/model.onnx)
  local: outputs/runs/local_patch/model.onnx
  global: outputs/runs/global_fcn/model.onnx
  own: outputs/runs/edge_unet/model.onnx
beta: 0.6                  # Eq. 5 (paper: 0.6)
threshold: 0.5             # a pixel is physical when Y > threshold
threads: null              # onnxruntime intra-op threads
# beta is chosen on the training towel's validation configurations only (as train.py split them)
validation:
  dataset_dir: data/paper_train_s0
  val_fraction: 0.2
  seed: 0
  frames: 64               # evenly spaced validation frames for the beta curve
  betas: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
out: outputs/evaluate
paper_table3:              # seed 003 Table 3, % correctly classified edge pixels (real cloths A-D)
  local: {a: 81, b: 78, c: 83, d: 74}
  fused: {a: 88, b: 86, c: 89, d: 89}
hydra:
  run:
    dir: outputs/evaluate/hydra/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
