# @package _global_
# Random-forest edge classifier: physical / non-physical for each pixel of V_d, from seed 000 §III's
# depth and curvature pixel tests placed per pixel (Shotton et al.: offsets / depth at the pixel).
# Trained on the painted labels of cfg.dataset_dir (the CNNs' data and split). The recipe is
# forests.training.run (train.py dispatches on a _target_ in forests.); quick run:
#   python train.py model=forest_edges model.trees=2 model.tests=50 model.pixels_per_tree=500
model:
  _target_: forests.towel.ForestEdges
  kind: forest_edges
  net: {name: forest_edges}     # names the Hydra run directory (train.yaml)
  trees: 60                     # seed 000 §VI: "above 60 trees recognition rate remains the same"
  tests: 5000                   # seed 000 §VI: 5000 random candidate tests per node
  thresholds: 70                # seed 000 §VI: 70 candidate thresholds per test
  min_samples: 4                # seed 000 §VI: 4 minimum samples per node
  max_depth: null               # seed 000 §VI: no restriction on the maximum depth
  subset: 0.5                   # fraction of training frames each tree samples from (seed 000 §III: "a
                                # randomly chosen subset"; no fraction given)
  pixels_per_tree: 4000         # class-balanced V_d pixels per tree (Shotton et al. subsample pixels
                                # per tree; count chosen so 60 trees train in ~10 min on 2 cores)
  test_mix: [1, 1, 1]           # relative frequency of seed 000's tests: 2-pixel depth, 3-pixel depth,
                                # 1-pixel |curvature| (the seed gives none)
  max_offset: 30.0              # pixel-metres: probes within +-30/depth px (~37 px at 0.8 m; the
                                # 50x50 local patch CNN sees +-25 px)
  outside: {depth: 10.0, curvature: 1000.0}   # what off-frame / missing probes read (m, 1/m):
                                # beyond the sensor's 4.5 m range and any cloth curvature
  channels:                     # seed 000 §III channels C1 (bilateral depth), C2 (mean curvature)
    bilateral_d: 5              # px, bilateral filter diameter (seed gives no values)
    sigma_color: 0.02           # m
    sigma_space: 2.0            # px
    blur: 5                     # px, average filter before the curvature
    focal: ${camera.fx}         # px, metric pixel pitch z/f for the curvature
  ref_window: 5                 # px, mean valid depth around a V_d pixel whose own depth is missing
  val_fraction: ${datamodule.val_fraction}
  max_configurations: ${datamodule.max_configurations}
  max_views: ${datamodule.max_views}
  seed: ${seed}
  progress: true
