# models=release: the model set committed in models/ (models/MANIFEST.json says how each was made;
# python scripts/release_models.py --check verifies the files). Names the release lacks keep runs'
# paths (it has no local / global detector, so method=fused needs models.local / models.global).
defaults:
  - runs
own: models/own.onnx
corner_state: models/corner_state.onnx
corner_locator: models/corner_locator.onnx
