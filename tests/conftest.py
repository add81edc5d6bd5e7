import os

# Headless rendering everywhere the tests run.
os.environ.setdefault("MUJOCO_GL", "osmesa")
