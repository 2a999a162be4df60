# python evaluate.py [models.own=...] [episodes.attempts=20] [stages=[table3,episodes]]
# Seed 003's evaluation from exported ONNX models: Table 3 (edge-pixel accuracy on unseen cloths
# a-d), then closed-loop unfolding attempts (Tables 1 and 2) with the folding-pattern planner.
defaults:
  - world: towel
  - camera: kinect_one
  - data: test
  - policy: folding
  - models: runs                 # the ONNX files read (models=release: the committed set in models/)
  - cloth@train_cloth: train
  - cloth@cloths.a: a
  - cloth@cloths.b: b
  - cloth@cloths.c: c
  - cloth@cloths.d: d
  - _self_

test_seed: 1000            # seed list of the evaluation frames (training data uses data_seed 0)
test_dir: data/${data.name}_{cloth}_s${test_seed}   # {cloth} is filled per cloth
generate: {workers: 2, max_retries: 5}
test_configurations: null # read only the first n configurations of each test set (quick looks)
beta: 0.6                  # Eq. 5 (paper: 0.6)
threshold: 0.5             # a pixel is physical when Y > threshold
threads: null              # onnxruntime intra-op threads
# Table 3's intervals over configurations (the unit its errors come in): percentile bootstrap,
# the same draws for every method; printed beside the Wilson intervals over pixels
table3_bootstrap: {resamples: 2000, seed: 0, level: 0.95}
# beta is chosen on the training towel's validation configurations only (as train.py split them)
validation:
  dataset_dir: data/paper_train_s0
  val_fraction: 0.2
  seed: 0
  frames: 64               # evenly spaced validation frames for the beta curve
  betas: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
out: outputs/evaluate
stages: [table3, episodes]
# Closed-loop attempts (src/unfolding). Each starts from TowelEnv.reset(seed) = the initial
# position; seeds first_seed.. are disjoint from every training / test-frame seed (checked).
episode_cloths: {train: '${train_cloth}', a: '${cloths.a}', b: '${cloths.b}', c: '${cloths.c}', d: '${cloths.d}'}
episodes:
  cloths: [train, a, b, c, d]
  methods: [own, fused, oracle]   # perception in the loop; oracle = ground-truth edge labels
  attempts: 20                     # per cloth and method (seed 003: 20)
  first_seed: 100000
  seeds: null                      # an explicit list of attempt seeds instead (e.g. rerun chosen attempts: '[200009,200015]')
  workers: 2
  strip_attempts: 2                # attempts per cloth drawn as a strip of frames (own model)
  resume: true                     # finished attempts are cached in <out>/attempts.jsonl
  reduced: false                   # marks the tables as a reduced-size run (make demo)
paper_table1: {both_ok: 75, classif_x_unfold_ok: 10, classif_ok_unfold_x: 15, both_x: 0, step_accuracy: 85.72}
paper_table2:              # seed 003 Table 2, % of 20 attempts: corner classification (all steps), unfolding
  a: {classification: 100, unfolding: 85}
  b: {classification: 85, unfolding: 80}
  c: {classification: 95, unfolding: 95}
  d: {classification: 95, unfolding: 85}
paper_table3:              # seed 003 Table 3, % correctly classified edge pixels (real cloths A-D)
  local: {a: 81, b: 78, c: 83, d: 74}
  fused: {a: 88, b: 86, c: 89, d: 89}
hydra:
  run:
    dir: outputs/evaluate/hydra/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
