"""The IK's keep-off from the simulated object, as a mink limit that also backs away.

mink's ``CollisionAvoidanceLimit`` bounds how fast a pair of geoms may close on each other,
``-d(gap) <= gain (gap - margin)`` per iteration, and once a pair is inside its margin only
forbids it to close further (``-d(gap) <= 0``). That is enough while only the robot moves. In
the teleop loop the obstacle is the simulated object, which moves too: a capsule grazed by a
finger rolls towards the others, a pushed box slides in. The limit then keeps the fingers
where the object has come to, inside the margin or inside the object, and the simulated
fingers, servoed to that pose, press it and can raise it off the table.

``KeepOffLimit`` keeps mink's bound outside the margin and, inside it, asks the pair to move
apart by the same gain times how far inside it is, so that the IK leaves an object that came to
the hand as it would have stopped short of it:

    -d(gap) <= gain (gap - margin)      for every pair, inside the margin or not

Backing away can be impossible within the other limits (a finger at its joint limit with the
object against its back): ``push`` set False restores mink's bound, and ``Retargeter`` does
that for the one iteration whose QP has no solution.

``dofs`` (a mask over the model's dofs; None: all) names the joints that may keep the pair
apart: the bound is on the gap's rate through those joints alone, as though the others did not
move it, so that they are neither moved to keep the pair apart nor held back by it (where they
carry a finger in, the next iteration finds it inside the margin and backs it out by its own
joints, as far as their range allows). A hand whose fingers are kept off through their own
joints (``teleop.hands`` ``finger_keep_off = "fingers"``) bends a finger back where the object
came under it, where with every joint free the IK may as well raise the whole hand, which a
floating base follows only with its lag.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np


class KeepOffLimit(mink.CollisionAvoidanceLimit):
    """mink's collision limit that backs a pair inside its margin out of it (module
    docstring); ``push`` False: mink's bound as it is; ``dofs``: the dofs that may move the
    pair apart (None: all)."""

    push = True

    def __init__(self, *args, dofs: np.ndarray | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.fixed = None if dofs is None else ~np.asarray(dofs, dtype=bool)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        constraint = super().compute_qp_inequalities(configuration, dt)
        if self.fixed is not None:
            constraint.G[:, self.fixed] = 0.0
        if not self.push:
            return constraint
        h, m, d = constraint.h, self.model, configuration.data
        margin, reach = self.minimum_distance_from_collisions, self.collision_detection_distance
        fromto = np.zeros(6)
        for idx in np.flatnonzero(h <= self.bound_relaxation):  # the pairs inside the margin
            a, b = self.geom_id_pairs[idx]
            gap = mujoco.mj_geomDistance(m, d, a, b, reach, fromto)
            h[idx] = self.gain * (gap - margin) / dt + self.bound_relaxation
        return constraint
