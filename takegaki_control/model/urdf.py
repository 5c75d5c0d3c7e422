"""Minimal URDF reader: links, joints and their numbers, no meshes.

Only what the serial-chain model needs is read: joint types, origins, axes,
limits and dynamics, and link inertials. Errors name the element at fault.
"""

from dataclasses import dataclass
import math
import os
from typing import Optional
import xml.etree.ElementTree as ElementTree

import numpy as np

from takegaki_control.errors import ModelError

JOINT_TYPES = ('revolute', 'continuous', 'prismatic', 'fixed')
#: The joint types that move (a degree of freedom each).
MOVABLE_TYPES = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class UrdfLink:
    """A link's inertial data.

    Attributes:
        name: Link name.
        mass_kg: Mass; 0 where the link has no ``<inertial>``.
        com_link: Centre of mass in the link frame, m.
        inertia_com_link: Inertia tensor about the centre of mass, axes of the
            link frame, kg m^2.
    """

    name: str
    mass_kg: float
    com_link: np.ndarray
    inertia_com_link: np.ndarray


@dataclass(frozen=True)
class UrdfJoint:
    """A joint between two links.

    Attributes:
        name: Joint name.
        kind: Joint type, one of ``JOINT_TYPES``.
        parent: Parent link name.
        child: Child link name.
        origin_rotation: Rotation of the joint frame in the parent link frame.
        origin_position: Position of the joint frame in the parent frame, m.
        axis: Unit axis in the joint frame.
        lower: Lower position limit (rad or m), -inf where none.
        upper: Upper position limit, +inf where none.
        effort: Effort limit (N m or N), +inf where none.
        velocity: Velocity limit (rad/s or m/s), +inf where none.
        damping: Viscous damping, N m s/rad.
        friction: Coulomb friction, N m.
    """

    name: str
    kind: str
    parent: str
    child: str
    origin_rotation: np.ndarray
    origin_position: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    effort: float
    velocity: float
    damping: float
    friction: float


@dataclass(frozen=True)
class UrdfRobot:
    """A parsed robot description.

    Attributes:
        name: Robot name.
        links: Links by name.
        joints: Joints by name, in document order.
    """

    name: str
    links: dict
    joints: dict

    @property
    def root_link(self) -> str:
        """Name of the one link that is no joint's child."""
        children = {joint.child for joint in self.joints.values()}
        roots = [name for name in self.links if name not in children]
        if len(roots) != 1:
            raise ModelError('robot', roots, 'a URDF needs exactly one root link')
        return roots[0]

    def child_joints(self, link_name: str) -> list['UrdfJoint']:
        """Joints whose parent is ``link_name``, in document order."""
        return [j for j in self.joints.values() if j.parent == link_name]

    def parent_joint(self, link_name: str) -> Optional['UrdfJoint']:
        """The joint whose child is ``link_name``, or None for the root."""
        for joint in self.joints.values():
            if joint.child == link_name:
                return joint
        return None


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix of URDF fixed-axis roll, pitch, yaw (rad): Rz Ry Rx."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(text, count, field, default):
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise ModelError(field, text, f'expected {count} numbers') from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ModelError(field, text, f'expected {count} finite numbers')
    return np.array(values)


def _attr_float(element, attribute, field, default):
    if element is None or element.get(attribute) is None:
        return default
    return float(_floats(element.get(attribute), 1, f'{field}.{attribute}', [default])[0])


def _origin(element, field):
    origin = element.find('origin')
    if origin is None:
        return np.eye(3), np.zeros(3)
    xyz = _floats(origin.get('xyz'), 3, f'{field}.origin.xyz', [0.0, 0.0, 0.0])
    rpy = _floats(origin.get('rpy'), 3, f'{field}.origin.rpy', [0.0, 0.0, 0.0])
    return rotation_from_rpy(*rpy), xyz


def _parse_link(element):
    name = element.get('name')
    field = f'link[{name}]'
    inertial = element.find('inertial')
    if inertial is None:
        return UrdfLink(name, 0.0, np.zeros(3), np.zeros((3, 3)))
    rotation, position = _origin(inertial, f'{field}.inertial')
    mass = _attr_float(inertial.find('mass'), 'value', f'{field}.inertial.mass', 0.0)
    if mass < 0.0:
        raise ModelError(f'{field}.inertial.mass', mass, 'mass must be >= 0')
    tensor = inertial.find('inertia')
    values = {key: _attr_float(tensor, key, f'{field}.inertial.inertia', 0.0)
              for key in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')}
    inertia = np.array([
        [values['ixx'], values['ixy'], values['ixz']],
        [values['ixy'], values['iyy'], values['iyz']],
        [values['ixz'], values['iyz'], values['izz']],
    ])
    return UrdfLink(name, mass, position, rotation @ inertia @ rotation.T)


def _parse_joint(element):
    name = element.get('name')
    field = f'joint[{name}]'
    joint_type = element.get('type')
    if joint_type not in JOINT_TYPES:
        raise ModelError(f'{field}.type', joint_type,
                         f'supported joint types are {", ".join(JOINT_TYPES)}')
    parent = element.find('parent')
    child = element.find('child')
    if parent is None or child is None:
        raise ModelError(field, name, 'a joint needs <parent link> and <child link>')
    rotation, position = _origin(element, field)
    axis_element = element.find('axis')
    axis = _floats(None if axis_element is None else axis_element.get('xyz'), 3,
                   f'{field}.axis.xyz', [1.0, 0.0, 0.0])
    norm = float(np.linalg.norm(axis))
    if joint_type != 'fixed' and norm < 1e-12:
        raise ModelError(f'{field}.axis.xyz', axis.tolist(), 'axis must be non-zero')
    limit = element.find('limit')
    dynamics = element.find('dynamics')
    lower, upper = -math.inf, math.inf
    if joint_type in ('revolute', 'prismatic') and limit is not None:
        lower = _attr_float(limit, 'lower', f'{field}.limit', 0.0)
        upper = _attr_float(limit, 'upper', f'{field}.limit', 0.0)
    return UrdfJoint(
        name=name, kind=joint_type, parent=parent.get('link'), child=child.get('link'),
        origin_rotation=rotation, origin_position=position,
        axis=axis / norm if norm > 0.0 else axis,
        lower=lower, upper=upper,
        effort=_attr_float(limit, 'effort', f'{field}.limit', math.inf),
        velocity=_attr_float(limit, 'velocity', f'{field}.limit', math.inf),
        damping=_attr_float(dynamics, 'damping', f'{field}.dynamics', 0.0),
        friction=_attr_float(dynamics, 'friction', f'{field}.dynamics', 0.0),
    )


def _check_name(element, kind, seen):
    name = element.get('name')
    if not name:
        raise ModelError(kind, name, f'every <{kind}> needs a name')
    if name in seen:
        raise ModelError(f'{kind}[{name}]', name, f'two <{kind}> elements have this name')


def parse_urdf(path_or_xml: str) -> UrdfRobot:
    """Parse a URDF file path or XML string.

    Args:
        path_or_xml: Path of a ``.urdf`` file, or the XML text itself (as in
            the ``robot_description`` parameter).

    Returns:
        UrdfRobot: links and joints.

    Raises:
        ModelError: The text is not a URDF this reader understands.
    """
    text = str(path_or_xml)
    if not text.lstrip().startswith('<'):
        if not os.path.isfile(text):
            raise ModelError('urdf', text, 'no such file, and not URDF XML text')
        with open(text, encoding='utf-8') as stream:
            text = stream.read()
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise ModelError('urdf', str(error), 'not well-formed XML') from None
    if root.tag != 'robot':
        raise ModelError('urdf', root.tag, 'root element must be <robot>')
    links: dict[str, UrdfLink] = {}
    for element in root.findall('link'):
        _check_name(element, 'link', links)
        link = _parse_link(element)
        links[link.name] = link
    joints: dict[str, UrdfJoint] = {}
    for element in root.findall('joint'):
        _check_name(element, 'joint', joints)
        joint = _parse_joint(element)
        for side in ('parent', 'child'):
            if getattr(joint, side) not in links:
                raise ModelError(f'joint[{joint.name}].{side}', getattr(joint, side),
                                 'names no link of this robot')
        joints[joint.name] = joint
    return UrdfRobot(root.get('name', ''), links, joints)


def urdf_joint_names(path_or_xml: str) -> tuple[str, ...]:
    """The movable joints of a URDF in the simulator's order, read without a simulator.

    PyBullet numbers the joints depth first from the root link, the children
    of a link in document order; this is that order, so a runner learns the
    bridge's joint order without starting a physics engine.

    Args:
        path_or_xml: URDF file path or XML text.

    Returns:
        tuple of str: Names of the revolute, continuous and prismatic joints.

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
