"""The package as installed into the venv: ament index entry and `ros2 run` executables."""

import os
import subprocess
import sys

from conftest import domain_range
import pytest

PACKAGE = 'takegaki_control'
#: This file's ROS_DOMAIN_IDs (conftest.TEST_DOMAINS).
DOMAINS = domain_range(__file__)
# Each node executable, started with a configuration error, must run its node code
# and exit 2 naming the offending parameter (a start-up check that needs no peers).
NODE_CHECKS = {
    'servo': (['-p', 'urdf_path:=/no/such/arm.urdf'], 'urdf_path'),
    'recorder': ([], 'output_dir'),
    'bridge': (['-p', 'period_s:=-1.0'], 'period_s'),
}


def _environment(domain_id=None):
    environment = dict(os.environ)
    if domain_id is not None:
        environment['ROS_DOMAIN_ID'] = str(domain_id)
    environment['AMENT_PREFIX_PATH'] = sys.prefix
    environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environment.pop('PYTHONPATH', None)
    return environment


def _installed():
    from importlib import metadata
    try:
        metadata.distribution(PACKAGE)
    except metadata.PackageNotFoundError:
        return False
    return True


pytestmark = pytest.mark.skipif(not _installed(), reason='package not installed in this venv; '
                                'scripts/test.sh installs it')


def test_ament_index_finds_the_package():
    """get_package_prefix finds the venv as the package's prefix; package.xml is shared."""
    code = ('from ament_index_python.packages import get_package_prefix, '
            'get_package_share_directory; import os; '
            f'print(get_package_prefix("{PACKAGE}")); '
            f'print(os.path.isfile(os.path.join(get_package_share_directory("{PACKAGE}"), '
            '"package.xml")))')
    output = subprocess.run([sys.executable, '-c', code], env=_environment(), check=True,
                            capture_output=True, text=True, cwd='/').stdout.split()
    assert os.path.realpath(output[0]) == os.path.realpath(sys.prefix)
    assert output[1] == 'True'


def test_lib_cli_runs():
    """lib/takegaki_control/takegaki (what `ros2 run` executes) is executable and runs."""
    path = os.path.join(sys.prefix, 'lib', PACKAGE, 'takegaki')
    assert os.access(path, os.X_OK), path
    result = subprocess.run([path, '--help'], env=_environment(), capture_output=True, text=True,
                            cwd='/', timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'usage' in result.stdout.lower()


@pytest.mark.parametrize('name', sorted(NODE_CHECKS))
def test_lib_node_executables_run(name):
    """lib/takegaki_control/<node> runs its node: a bad parameter exits 2, naming it."""
    path = os.path.join(sys.prefix, 'lib', PACKAGE, name)
    assert os.access(path, os.X_OK), path
    arguments, parameter = NODE_CHECKS[name]
    domain_id = DOMAINS[sorted(NODE_CHECKS).index(name)]
    result = subprocess.run([path, '--ros-args'] + arguments, env=_environment(domain_id),
                            capture_output=True, text=True, cwd='/', timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert parameter in result.stdout + result.stderr
    assert 'Traceback' not in result.stderr


def test_shipped_config_is_installed():
    """The URDFs are installed under share/takegaki_control/config and found from outside."""
    code = ('from takegaki_control.resources import config_path; '
            'print(config_path("urdf", "arm_6dof.urdf"))')
    output = subprocess.run([sys.executable, '-c', code], env=_environment(), check=True,
                            capture_output=True, text=True, cwd='/').stdout.strip()
    assert output.startswith(os.path.join(sys.prefix, 'share', PACKAGE, 'config'))


def test_cli_model_summary_from_install():
    """The installed `takegaki model` prints the 6-DOF arm's mass and joints."""
    result = subprocess.run([os.path.join(sys.prefix, 'bin', 'takegaki'), 'model',
                             'arm_6dof.urdf', '--json'], env=_environment(), capture_output=True,
                            text=True, cwd='/', timeout=60, check=True)
    assert '"mass_kg": 9.81' in result.stdout


def test_launch_and_params_files_are_installed():
    """The launch files and their parameter files are in the venv's share/takegaki_control."""
    share = os.path.join(sys.prefix, 'share', PACKAGE)
    for name in ('sim_arm.launch.py', 'cacs_si.launch.py', 'jcs_6dof.launch.py'):
        assert os.path.isfile(os.path.join(share, 'launch', name)), name
    for name in ('cacs_si.yaml', 'jcs_6dof.yaml'):
        assert os.path.isfile(os.path.join(share, 'config', 'params', name)), name


def test_package_xml_is_a_valid_format_3_manifest():
    """package.xml parses as colcon-ros and rosdep read it (catkin_pkg): name, ament_python.

    An XML error (e.g. ``--`` inside a comment) makes colcon take the package for a
    plain Python one, which then installs no ament index hooks.
    """
    from catkin_pkg.package import parse_package
    package = parse_package(os.path.join(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__))), 'package.xml'))
    assert package.name == PACKAGE
    assert package.package_format == 3
    assert package.get_build_type() == 'ament_python'
    assert 'rclpy' in {dependency.name for dependency in package.exec_depends}
