# @package _global_
# Hough forest (seed 000 §IV, Gall et al.): from a whole depth frame, is the lateral real corner on
# a side visible, and where is it. Pixel tests in bbox mode: positions normalised to the bounding
# box of the cloth (the depth band Z_EE +- gamma). One forest for both sides: the right side is
# the left side of the mirrored frame, so every training frame gives two samples. Quick run:
#   python train.py model=hough_corner model.trees=2 model.tests=50
model:
  _target_: forests.towel.HoughCorner
  kind: hough_corner
  net: {name: hough_corner}     # names the Hydra run directory (train.yaml)
  trees: 60                     # seed 000 §VI: the same configuration for random and Hough forests
  tests: 5000                   # seed 000 §VI
  thresholds: 70                # seed 000 §VI
  min_samples: 4                # seed 000 §VI
  max_depth: null               # seed 000 §VI
  subset: 0.7                   # fraction of the samples per tree (seed 000 §III: "a randomly chosen
                                # subset"; no fraction given)
  test_mix: [1, 1, 1]           # 2-pixel depth, 3-pixel depth, 1-pixel |curvature|
  regression_p: 0.5             # probability that a node minimises the offset spread D (Eq. 4) rather
                                # than the class entropy (Eq. 3); Gall et al. choose at random
  spread: euclidean             # Eq. 4's d: euclidean (as written) or squared (Gall et al., faster)
  sigma: 4.0                    # px, Gaussian filter of the Hough image (seed 000 gives no value)
  canonical: 96                 # px: the cloth's bbox resampled to 96x96 (bbox-normalised tests read
                                # the same places; null = the bbox at full resolution)
  gamma: ${preprocess.gamma}    # m, the cloth's depth band Z_EE +- gamma (seed 003's filter)
  hit_radius: 10.0              # px, a predicted visible corner within this is a hit (validation)
  outside: {depth: 10.0, curvature: 1000.0}   # what off-box / missing probes read (m, 1/m)
  channels:
    bilateral_d: 5
    sigma_color: 0.02
    sigma_space: 2.0
    blur: 5
    focal: ${camera.fx}
  val_fraction: ${datamodule.val_fraction}
  max_configurations: ${datamodule.max_configurations}
  max_views: ${datamodule.max_views}
  seed: ${seed}
  progress: true
