# @package _global_
# This project's learned folding-pattern classifier (src/unfolding/statenet.py): a small CNN on a
# window around each lateral point (depth band, silhouette, physical / non-physical edges) that
# predicts the lateral point's state (real corner, folded backward, forward visible / hidden,
# unknown). None of these numbers is from a paper: they are chosen here.
defaults:
  - override /datamodule: corner_states
model:
  _target_: unfolding.statetrain.CornerStateModule
  _convert_: all
  net: {name: corner_state, widths: [32, 64, 128, 128], hidden: 128, dropout: 0.3}
  input:
    window_rel: 0.6        # window side / the silhouette's height (scale-free across cloth sizes)
    min_window_px: 48      # px: clamp of the window side (the 512x424 frame)
    max_window_px: 240
    size: 80               # px: the net's input (the window resized to size x size)
    lead: 0.15             # fraction of the window outside the cloth, beyond the lateral point
    gamma: ${world.labels.gamma}
    threshold: 0.5         # P(physical) above which an edge pixel counts as physical
    close_px: 2            # as policy.corners.close_px (the silhouette of corners.analyse)
    tie_px: 1.0            # as policy.corners.tie_px
    min_cloth_px: 200      # as policy.corners.min_cloth_px
    detail_m: null         # m: a 5th channel, the cloth's depth about its median in the window / detail_m
                           # (clipped to +-1; null = off, the 4-channel input of the models trained so far)
    context_rel: null      # a second, wider window about the same point (side / the silhouette's height),
                           # its 4 channels after the first 4 at the same net size (null = off; not with detail_m)
    max_context_px: 400    # px: the context window's clamp (min_window_px is shared)
  optimizer: {name: adamw, lr: 1.0e-3, weight_decay: 1.0e-4}
  scheduler: null          # constant rate (the release's recipe), or {name: cosine, T_max: 20} (decay to 0 over the
                           # 20 epochs) / {name: plateau, factor: 0.3, patience: 2} on val/acc: edgenet.lit.optimizers
                           # Cosine over 20 epochs, tried: held-out training towel +0.6 [-0.3, +1.7] (3 seeds),
                           # not adopted; the unseen cloths +0.2 to +2.6 (docs/state_cosine.txt)
  augment:
    flip_edges: 0.05       # fraction of edge pixels whose class is swapped (edge-classifier errors)
    flip_segments: 0.0     # probability that a whole connected run of one edge class is swapped (0 = off):
                           # an edge classifier on an unseen cloth misreads whole outline edges
    shift_px: 3            # random shift of the window, in net pixels
    relief: [0.6, 1.25]    # depth channel scaled per window, log-uniform in this range (null = off):
                           # the edge models' datamodule.scale / relief recipe (make train-scale-*)
  class_weight_power: 0.5  # class weights = (1 / frequency) ** this
