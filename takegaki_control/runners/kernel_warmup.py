"""Compile a scenario's numba kernels before a lock-step run over ROS starts (issue 10).

The servo's kernels (:mod:`takegaki_control.model.chain_kernel`, the
adaptation's) are compiled on their first call and cached on disk. With a
cold cache the servo node's first cycle compiled them: 17.6 s measured for
fig7_6, beyond the bridge's lock-step timeout, so the bridge's
missing-command policy acted on the first cycles and the run left its
in-process twin from cycle 1 (crank turn 5.82 s instead of 5.29 s). The ROS
runner calls :func:`warm_kernels` first: the nodes then load the compiled
kernels from the cache, and their first cycle takes as long as any other.
"""

import numpy as np

from takegaki_control.errors import TakegakiError
from takegaki_control.law.servo import Servo

#: Servo cycles stepped: the first, and one with a velocity difference.
_WARM_CYCLES = 2


def warm_kernels(scenario):
    """Step a throw-away Servo of ``scenario`` at its initial state (fills the kernel cache).

    Args:
        scenario: A :class:`~takegaki_control.runners.scenario.Scenario`.

    Returns:
        bool: True if the cycles ran; False if the servo refused the state (the
        run itself reports that).
    """
    servo = Servo(scenario.model, scenario.servo)
    q = np.asarray(scenario.initial_positions, dtype=float)
    q_dot = np.zeros_like(q)
    measured = dict.fromkeys(servo.task.needs_measurements, 0.0)
    try:
        for k in range(_WARM_CYCLES):
            servo.step(k * scenario.period_s, q, q_dot, measured or None)
    except TakegakiError:
        return False
    return True
