"""What the grip of the crank carries: the handle constraint force (thesis §7.4(3)).

The hand holds the handle through a PyBullet constraint (:class:`~sim_bridge.crank.Crank`).
The force the constraint applied in the last physics step is the force
between hand and handle: the "handle force" of the crank experiment. A
servo that pushes against the circle the handle must follow (r, z) sees it
grow; a servo that only pushes along the circle (the thesis's choice: no
feedback on r) keeps it small.
"""

import math

import numpy as np
import pybullet


def handle_force_n(crank, client_id):
    """Force of the grip constraint in the last physics step, world frame, N.

    Args:
        crank: A :class:`~sim_bridge.crank.Crank` still holding the handle.
        client_id: The physics client of the crank's plant (``Plant.client_id``).

    Returns:
        np.ndarray: (3,) linear constraint force, N (zeros once released or
        before the first step). PyBullet reports the constraint's applied
        impulse over the step as a force; for a fixed grip the moments are
        left out.
    """
    constraint = crank.constraint_id
    if constraint is None:
        return np.zeros(3)
    state = pybullet.getConstraintState(constraint, physicsClientId=client_id)
    force = np.zeros(3)
    values = np.asarray(state[:3], dtype=float)
    force[:values.size] = values
    return force


def handle_force_magnitude_n(crank, client_id):
    """|handle force| of the last physics step, N (see :func:`handle_force_n`)."""
    force = handle_force_n(crank, client_id)
    return math.sqrt(float(force @ force))
