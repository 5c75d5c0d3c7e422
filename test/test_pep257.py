"""ament pep257 lint of the whole package (ROS 2 package template style)."""

import os

from ament_pep257.main import main
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = ['takegaki_control', 'sim_bridge', 'test', 'bench', 'launch', 'setup.py']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """Every docstring follows PEP 257 in the Google convention (our docstring style).

    D107 is ignored: constructor arguments are documented on the class, as
    Google style does.
    """
    paths = [os.path.join(ROOT, p) for p in PATHS if os.path.exists(os.path.join(ROOT, p))]
    rc = main(argv=['--convention', 'google', '--add-ignore', 'D107', '--'] + paths)
    assert rc == 0, 'Found docstring style errors'
