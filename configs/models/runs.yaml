# evaluate.py's models.<name>: ONNX exports (train.py writes <run>/model.onnx), each overridable
# (models.own=path.onnx); models=release reads the committed set in models/ instead. The defaults
# are what `make models` writes (the scale recipes, the own model's averaged pair); the shorter
# `make train-local` / `make train-own` runs write outputs/runs/local_patch and edge_unet, for
# models.local=... / models.own=...
local: outputs/runs/local_patch_scale/model.onnx
global: outputs/runs/global_fcn/model.onnx
own: outputs/runs/edge_unet_pair/model.onnx
forest_edges: null       # forest baseline (train.py model=forest_edges writes <run>/model.npz)
hough_corner: null       # method=hough's Hough forest (train.py model=hough_corner, <run>/model.npz)
corner_state: outputs/runs/corner_state/model.onnx   # policy.pattern=learned (train.py model=corner_state)
corner_locator: outputs/runs/corner_locator/model.onnx   # policy.locator (train.py model=corner_locator)
