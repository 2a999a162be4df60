# @package _global_
# This project's corner locator (src/unfolding/statenet.py CornerLocatorModel): on the corner-state
# classifier's window around each lateral point (same input recipe, from model/corner_state), a
# heat map of where a free corner of the cloth (one adjacent to the held corner) lies, and whether
# one lies in the window. The planner grasps its peak for a visible forward fold instead of
# following the hem to its first turn (policy.locator). No paper gives these numbers.
defaults:
  - corner_state
  - override /datamodule: corner_locations
  - _self_
model:
  _target_: unfolding.statetrain.CornerLocatorModule
  net: {name: corner_locator, widths: [32, 64, 128, 128], hidden: 64, dropout: 0.3}
  loss:
    sigma_px: 2.0          # net px (about 3.8 frame px at window 150): the target Gaussians' width
    presence_weight: 1.0   # weight of the "a free corner lies in the window" BCE
    tol_px: 4.0            # net px: val/acc counts a peak this close to a free corner as right
    min_presence: 0.5      # val/acc: P(present) at or above which a corner is predicted
