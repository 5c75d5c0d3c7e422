"""URDF reader: parsed numbers and errors that name the element at fault."""

from conftest import ARM6_URDF
import numpy as np
import pytest
from takegaki_control.errors import ModelError
from takegaki_control.model.urdf import parse_urdf, rotation_from_rpy

MINIMAL = """<robot name="r">
  <link name="a"/>
  <link name="b"><inertial><origin xyz="0 0 -0.1" rpy="0 0 1.5707963267948966"/>
    <mass value="2"/><inertia ixx="1" iyy="2" izz="3" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j" type="{type}"><parent link="a"/><child link="b"/>
    <axis xyz="{axis}"/><limit lower="-1" upper="1" effort="5" velocity="2"/></joint>
</robot>"""


def test_parses_file_and_text():
    """A file path and the same XML text parse to the same joints and links."""
    with open(ARM6_URDF, encoding='utf-8') as stream:
        text = stream.read()
    from_file, from_text = parse_urdf(ARM6_URDF), parse_urdf(text)
    assert list(from_file.joints) == list(from_text.joints)
    assert from_file.links['link3'].mass_kg == 2.12
    assert from_file.joints['joint4'].effort == 20.0


def test_inertia_is_rotated_into_the_link_frame():
    """The inertial origin's rpy rotates the tensor into the link frame; axis is normalised."""
    robot = parse_urdf(MINIMAL.format(type='revolute', axis='0 0 2'))
    inertia = robot.links['b'].inertia_com_link
    np.testing.assert_allclose(np.diag(inertia), [2, 1, 3], atol=1e-12)
    np.testing.assert_allclose(robot.joints['j'].axis, [0, 0, 1])


def test_rpy_convention():
    """URDF rpy is fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    rotation = rotation_from_rpy(0.3, 0.0, 0.0) @ np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(rotation, [0, np.cos(0.3), np.sin(0.3)])
    combined = rotation_from_rpy(0.1, 0.2, 0.3)
    expected = rotation_from_rpy(0, 0, 0.3) @ rotation_from_rpy(0, 0.2, 0) @ rotation_from_rpy(
        0.1, 0, 0)
    np.testing.assert_allclose(combined, expected)


@pytest.mark.parametrize('text,field', [
    (MINIMAL.format(type='planar', axis='0 0 1'), 'joint[j].type'),
    (MINIMAL.format(type='revolute', axis='0 0 0'), 'joint[j].axis.xyz'),
    (MINIMAL.format(type='revolute', axis='0 nan 1'), 'joint[j].axis.xyz'),
    (MINIMAL.format(type='revolute', axis='0 1'), 'joint[j].axis.xyz'),
    (MINIMAL.format(type='revolute', axis='0 0 1').replace('value="2"', 'value="-2"'),
     'link[b].inertial.mass'),
    (MINIMAL.format(type='revolute', axis='0 0 1').replace('<child link="b"/>',
                                                           '<child link="c"/>'),
     'joint[j].child'),
    ('<robot name="r"><link name="a">', 'urdf'),
    ('<notrobot/>', 'urdf'),
    ('/no/such/file.urdf', 'urdf'),
])
def test_errors_name_the_field(text, field):
    """Malformed descriptions raise ModelError naming the element at fault."""
    with pytest.raises(ModelError) as error:
        parse_urdf(text)
    assert error.value.field == field
