# models=release: the model set committed in models/ (models/MANIFEST.json says how each was made;
# python scripts/release_models.py --check verifies the files). Names the release lacks keep runs'
# paths: this release has no corner locator, so add policy.locator.states=[] (follow the hem).
defaults:
  - runs
own: models/own.onnx
corner_state: models/corner_state.onnx
