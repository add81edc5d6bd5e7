"""The synthetic human hand: model, pose prior, views, depth rendering, grasps of objects, data.

Rendering is headless by default: ``estimator``'s package sets ``MUJOCO_GL=osmesa`` unless it is
set already, before any of its modules imports MuJoCo.
"""
