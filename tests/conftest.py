import os

# Headless rendering (GLFW has no display here); must be set before mujoco is imported.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MOLE_QUIET", "1")
