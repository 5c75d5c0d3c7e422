"""The URDF's joint order read by the model's reader (model.urdf), against PyBullet's."""

from conftest import ARM6_URDF, CRANK_URDF, SI_URDF
import pytest
from takegaki_control.model.urdf import urdf_joint_names

_INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
             'ixz="0" iyz="0"/></inertial>')


def _joint(name, parent, child, kind='revolute'):
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')


#: A branched tree whose document order (links and joints) is not its depth-first order.
TREE_URDF = ('<robot name="tree">'
             + ''.join(f'<link name="{n}">{_INERTIAL}</link>'
                       for n in ('c2', 'base', 'a', 'b', 'c', 'd', 'e'))
             + _joint('jd', 'b', 'd') + _joint('jc', 'a', 'c') + _joint('ja', 'base', 'a')
             + _joint('jfix', 'base', 'e', 'fixed') + _joint('jb', 'base', 'b')
             + _joint('je2', 'c', 'c2', 'continuous') + '</robot>')


@pytest.mark.parametrize('urdf', [SI_URDF, ARM6_URDF, CRANK_URDF, 'tree'])
def test_urdf_order_is_pybullets(urdf, tmp_path):
    """urdf_joint_names lists the movable joints in the order PyBullet numbers them."""
    from sim_bridge import Plant
    if urdf == 'tree':
        urdf = str(tmp_path / 'tree.urdf')
        with open(urdf, 'w', encoding='utf-8') as stream:
            stream.write(TREE_URDF)
    plant = Plant(urdf)
    try:
        assert urdf_joint_names(urdf) == tuple(plant.joint_names)
    finally:
        plant.close()


def test_tree_order_is_depth_first_not_document_order():
    """In the branched tree the order is depth first (children in document order)."""
    assert urdf_joint_names(TREE_URDF) == ('ja', 'jc', 'je2', 'jb', 'jd')
