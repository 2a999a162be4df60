"""The simulated world: a MuJoCo towel, a two-arm robot, a Kinect-like camera, labels, datasets."""
import os as _os

# Headless rendering: OSMesa unless the user chose another backend (egl, glfw) before import.
_os.environ.setdefault("MUJOCO_GL", "osmesa")
_os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])
