"""Checks of a URDF before PyBullet loads it.

PyBullet 3.2.7 crashes (SIGSEGV) on a URDF with two root links or with a
link that is the child of two joints, integrates NaN from the first step
with a NaN or infinite mass or inertia, loads a negative mass as it is,
silently replaces an inertia tensor that is not positive semi-definite or
violates the triangle inequality by zero, turns an unknown joint type into
a fixed joint, and ignores a joint limit whose lower bound exceeds the upper
one. :func:`check_urdf` reads the description with the servo's own parser
(:func:`takegaki_control.model.urdf.parse_urdf`: well-formed XML, unique names,
known joint types, finite numbers, masses >= 0, joints naming existing
links) and then checks what PyBullet needs on top: one tree, physical
inertias and ordered limits. Every error names the element at fault.
"""

import numpy as np

from takegaki_control.errors import ModelError
from takegaki_control.model.urdf import parse_urdf

#: Relative tolerance on principal moments (of the tensor's trace): rounding in a
#: rotated or generated tensor is not a violation.
INERTIA_TOLERANCE = 1e-9


def _check_tree(robot):
    """Exactly one root, at most one parent joint per link, every link below the root."""
    parents = {}
    for joint in robot.joints.values():
        parents.setdefault(joint.child, []).append(joint.name)
    for link, joints in parents.items():
        if len(joints) > 1:
            raise ModelError(f'link[{link}]', joints,
                             'is the child of more than one joint; a URDF is a tree')
    roots = [name for name in robot.links if name not in parents]
    if not roots:
        raise ModelError('robot', robot.name,
                         'no root link: every link is the child of a joint (a closed loop)')
    if len(roots) > 1:
        main = next((name for name in roots if robot.child_joints(name)), roots[0])
        extra = next(name for name in roots if name != main)
        raise ModelError(f'link[{extra}]', roots,
                         f'a second root link (no joint has it as its child; the root is '
                         f'{main}): a URDF has exactly one root')
    reached, stack = set(), [roots[0]]
    while stack:
        link = stack.pop()
        reached.add(link)
        stack.extend(joint.child for joint in robot.child_joints(link))
    for link in robot.links:
        if link not in reached:
            raise ModelError(f'link[{link}]', parents.get(link),
                             f'not below the root link {roots[0]}: its joints form a '
                             'closed loop')


def _check_inertia(link):
    """The tensor about the centre of mass: positive semi-definite, triangle inequality."""
    field = f'link[{link.name}].inertial.inertia'
    moments = np.linalg.eigvalsh(link.inertia_com_link)  # principal moments, ascending
    tolerance = INERTIA_TOLERANCE * max(float(np.abs(moments).sum()), 1e-12)
    if moments[0] < -tolerance:
        raise ModelError(field, moments.tolist(),
                         'not positive semi-definite: a principal moment is negative '
                         '(PyBullet would replace the tensor by zero)')
    if moments[0] + moments[1] < moments[2] - tolerance:
        raise ModelError(field, moments.tolist(),
                         'principal moments violate the triangle inequality I1 + I2 >= I3 '
                         'of a rigid body (PyBullet would replace the tensor by zero)')


def _check_limits(joint):
    """Effort and velocity limits >= 0; lower <= upper where a joint is limited."""
    field = f'joint[{joint.name}].limit'
    for name in ('effort', 'velocity'):
        value = getattr(joint, name)
        if value < 0.0:
            raise ModelError(f'{field}.{name}', value, f'a {name} limit must be >= 0')
    if joint.lower > joint.upper:
        raise ModelError(field, [joint.lower, joint.upper],
                         'lower > upper (PyBullet would drop the limit)')


def check_urdf(path_or_xml):
    """Parse a URDF and check that PyBullet can load it faithfully.

    Args:
        path_or_xml: Path of a ``.urdf`` file, or the XML text itself.

    Returns:
        takegaki_control.model.urdf.UrdfRobot: The parsed description.

    Raises:
        ModelError: ``field`` names the element at fault, e.g.
            ``link[orphan]`` (a second root), ``link[link2].inertial.mass``,
            ``link[link2].inertial.inertia``, ``joint[j3].type``,
            ``joint[j3].parent``, ``joint[j3].limit``; ``urdf`` for a missing
            file or malformed XML.
    """
    robot = parse_urdf(path_or_xml)
    _check_tree(robot)
    for link in robot.links.values():
        _check_inertia(link)
    for joint in robot.joints.values():
        _check_limits(joint)
    return robot
