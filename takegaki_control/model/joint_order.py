"""The URDF's joint order (the simulator's) and the servo chain's, read without a simulator.

PyBullet numbers the joints of a URDF depth first from the root link, the
children of a link in document order; :func:`urdf_joint_names` gives the
movable ones in that order from the model's own reader, so a runner needs no
physics engine to learn it. :func:`chain_permutation` is the one check that
the servo's chain holds every movable joint of the URDF.
"""

from typing import Optional, Sequence

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.model.robot_model import MOVABLE_TYPES
from takegaki_control.model.urdf import parse_urdf


def urdf_joint_names(path_or_xml: str) -> tuple[str, ...]:
    """The movable joints of a URDF in the simulator's order (depth first from the root).

    Args:
        path_or_xml: URDF file path or XML text.

    Returns:
        tuple of str: Joint names.

    Raises:
        ModelError: The description cannot be read, or has no single root link.
    """
    robot = parse_urdf(path_or_xml)
    names: list[str] = []

    def visit(link: str) -> None:
        for joint in robot.child_joints(link):
            if joint.kind in MOVABLE_TYPES:
                names.append(joint.name)
            visit(joint.child)
    visit(robot.root_link)
    return tuple(names)


def chain_permutation(chain_names: Sequence[str], urdf_names: Sequence[str],
                      tip_link: str) -> Optional[np.ndarray]:
    """Where each chain joint sits in the URDF order, or None if the orders agree.

    Args:
        chain_names: The servo chain's joint names (``RobotModel.joint_names``).
        urdf_names: The URDF's movable joints in the simulator's order.
        tip_link: The chain's tip link, named in the error.

    Returns:
        np.ndarray or None: ``p`` with ``q_chain = q_urdf[p]``; None if equal.

    Raises:
        ConfigError: (field ``arm.tip_link``) the chain does not hold every
            movable joint of the URDF.
    """
    chain_names, urdf_names = tuple(chain_names), tuple(urdf_names)
    if chain_names == urdf_names:
        return None
    if sorted(chain_names) != sorted(urdf_names):
        raise ConfigError('arm.tip_link', tip_link,
                          f'the chain {list(chain_names)} must hold every movable joint '
                          f'of the URDF {list(urdf_names)}')
    return np.array([urdf_names.index(name) for name in chain_names])
