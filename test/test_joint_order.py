"""Tests of takegaki_control.runners.joint_order: the servo's joints against the URDF's."""

from types import SimpleNamespace

import numpy as np
import pytest
from takegaki_control.errors import ConfigError
from takegaki_control.runners.joint_order import joint_permutation


def _model(*names):
    return SimpleNamespace(joint_names=tuple(names), tip_link='hand')


def test_same_order_needs_no_permutation():
    """The URDF's order and the chain's agree: None (nothing to reorder)."""
    assert joint_permutation(['a', 'b', 'c'], _model('a', 'b', 'c')) is None


def test_another_order_gives_where_each_model_joint_is():
    """Each model joint i sits at p[i] in the URDF's order."""
    urdf = ['c', 'a', 'b']
    p = joint_permutation(urdf, _model('a', 'b', 'c'))
    np.testing.assert_array_equal(p, [1, 2, 0])
    assert [urdf[i] for i in p] == ['a', 'b', 'c']


@pytest.mark.parametrize('urdf', [['a', 'b'], ['a', 'b', 'c', 'd'], ['a', 'b', 'x']])
def test_a_chain_missing_or_adding_a_joint_is_refused(urdf):
    """A chain not holding exactly the URDF's movable joints: ConfigError at arm.tip_link."""
    with pytest.raises(ConfigError) as caught:
        joint_permutation(urdf, _model('a', 'b', 'c'))
    assert caught.value.field == 'arm.tip_link'
    assert 'must hold every movable joint' in caught.value.reason
