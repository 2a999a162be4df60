"""Network builders (keyword-only arguments, torchvision style)."""
from .edgeunet import EdgeUNet, edge_unet
from .global_fcn import GlobalFCN, global_fcn
from .local_patch import DenseLocal, LocalPatchNet, local_patch

BUILDERS = {"local_patch": local_patch, "global_fcn": global_fcn, "edge_unet": edge_unet}
