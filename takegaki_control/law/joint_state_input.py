"""A JointState's contents (names, positions, velocities) as arrays in the model's joint order.

ROS-free, so the servo node's input path can be tested without DDS: the
node hands the message's fields over, gets (q, q_dot) or an ``InputError``
naming the field (plausibility is the servo's, ``Servo.step``).
"""

from typing import Optional, Sequence

import numpy as np

from takegaki_control.errors import InputError


class JointStateReader:
    """Maps JointState fields by name onto ``joint_names`` (any order, extra joints ignored).

    Args:
        joint_names: The model's joint names, in its order.
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(joint_names)
        self._names: Optional[list] = None
        self._index = None

    def _map_names(self, names):
        positions = {}
        for index, name in enumerate(names):
            if not isinstance(name, str):
                raise InputError('joint_states.name', list(names), 'names must be strings')
            if name in positions:
                raise InputError('joint_states.name', list(names), f'joint {name!r} twice')
            positions[name] = index
        missing = [name for name in self.joint_names if name not in positions]
        if missing:
            raise InputError('joint_states.name', list(names), f'missing joint(s) {missing}')
        return np.array([positions[name] for name in self.joint_names], dtype=np.intp)

    def read(self, names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
             use_velocity: bool = True) -> tuple[np.ndarray, Optional[np.ndarray]]:
        """Return (q, q_dot) in model order; q_dot is None without velocities.

        Args:
            names: ``JointState.name``.
            position, velocity: ``JointState.position``, ``.velocity`` (sequences of floats).
            use_velocity: Read ``velocity`` (an unused velocity field is not checked).

        Raises:
            InputError: Missing or doubled joint, or lengths that do not match ``name``.
        """
        if names != self._names:
            self._index = self._map_names(names)
            self._names = list(names)
        if len(position) != len(names):
            raise InputError('joint_states.position', len(position),
                             f'expected {len(names)} entries, one per name')
        q = np.asarray(position, dtype=np.float64)[self._index]
        q_dot = None
        if use_velocity and len(velocity):
            if len(velocity) != len(names):
                raise InputError('joint_states.velocity', len(velocity),
                                 f'expected 0 or {len(names)} entries, one per name')
            q_dot = np.asarray(velocity, dtype=np.float64)[self._index]
        return q, q_dot
