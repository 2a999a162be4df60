# Samples for model=corner_locator: the corner-state windows, with the free corners' positions.
defaults:
  - corner_states
  - _self_
_target_: unfolding.statetrain.CornerLocatorData
