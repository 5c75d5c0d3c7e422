"""colcon builds the package into a workspace where the ROS tools find it, and its tests run.

A copy of the source tree goes into a temporary workspace; ``colcon build``
installs it, and after sourcing ``install/setup.bash`` the ament index
resolves the package to ``install/takegaki_control``: the executables under
``lib/takegaki_control`` (where ``ros2 run`` looks), ``package.xml``,
``config`` and ``launch`` under ``share/takegaki_control``. ``colcon test``
on a small DDS-free selection must run pytest and more than 0 tests (with
only ``tests_require``, which setuptools >= 72 drops, colcon fell back to
unittest and reported 0 tests as a success).
"""

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = 'takegaki_control'
EXECUTABLES = ('servo', 'bridge', 'recorder', 'takegaki')
#: What the inner ``colcon test`` runs: DDS-free and a few seconds long.
SELECTION = 'test_scenario or test_launch_file_references_exist'
#: Not copied into the workspace (environments, outputs, caches).
IGNORED = ('.venv', '.git', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info',
           '.pytest_cache', '*.pyc')
COLCON = os.path.join(os.path.dirname(sys.executable), 'colcon')


def _colcon_missing():
    try:
        import colcon_core  # noqa: F401
    except ImportError:
        return 'colcon is not installed (pip install -r requirements-test.txt)'
    if not os.access(COLCON, os.X_OK):
        return f'no colcon executable next to {sys.executable}'
    if shutil.which('bash') is None:
        return 'no bash to source install/setup.bash'
    return None


pytestmark = pytest.mark.skipif(_colcon_missing() is not None,
                                reason=_colcon_missing() or '')


def _environment():
    environment = dict(os.environ)
    environment['PATH'] = os.pathsep.join([os.path.dirname(sys.executable),
                                           environment.get('PATH', '')])
    environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environment.pop('PYTHONPATH', None)
    environment.pop('PYTEST_ADDOPTS', None)
    return environment


def _run(command, cwd, timeout_s=300):
    result = subprocess.run(command, cwd=cwd, env=_environment(), capture_output=True,
                            text=True, timeout=timeout_s)
    assert result.returncode == 0, (f'{command} exited {result.returncode}\n'
                                    + result.stdout[-4000:] + result.stderr[-4000:])
    return result.stdout


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """A colcon workspace with a copy of this package, built (copy install)."""
    root = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(ROOT, root / 'src' / PACKAGE, ignore=shutil.ignore_patterns(*IGNORED))
    _run([COLCON, 'build', '--packages-select', PACKAGE], cwd=str(root))
    return root


def _sourced(workspace, code):
    """Run Python ``code`` in bash after sourcing the workspace's install/setup.bash."""
    script = (f'source {workspace}/install/setup.bash && '
              f'{sys.executable} -c "$0"')
    return _run(['bash', '-c', script, code], cwd='/')


def test_sourced_workspace_resolves_the_package(workspace):
    """After setup.bash the ament index gives install/takegaki_control, as `ros2 run` uses it."""
    code = ('import os, takegaki_control\n'
            'from ament_index_python.packages import get_package_prefix\n'
            'from ament_index_python.packages import get_package_share_directory\n'
            f'print(get_package_prefix("{PACKAGE}"))\n'
            f'print(get_package_share_directory("{PACKAGE}"))\n'
            'print(os.path.dirname(takegaki_control.__file__))\n')
    prefix, share, module = _sourced(workspace, code).split()
    install = os.path.join(str(workspace), 'install', PACKAGE)
    assert os.path.realpath(prefix) == os.path.realpath(install)
    assert os.path.realpath(share) == os.path.realpath(os.path.join(install, 'share', PACKAGE))
    assert os.path.realpath(module).startswith(os.path.realpath(install))


def test_installed_layout(workspace):
    """Executables in lib/<pkg>, package.xml, config and launch in share/<pkg>, index marker."""
    install = workspace / 'install' / PACKAGE
    for name in EXECUTABLES:
        path = install / 'lib' / PACKAGE / name
        assert path.is_file() and os.access(path, os.X_OK), path
    share = install / 'share' / PACKAGE
    assert (share / 'package.xml').is_file()
    for relative in ('urdf/si_4dof.urdf', 'urdf/arm_6dof.urdf', 'params/cacs_si.yaml',
                     'params/jcs_6dof.yaml', 'scenarios/fig6_5.yaml'):
        assert (share / 'config' / relative).is_file(), relative
    for name in ('sim_arm.launch.py', 'cacs_si.launch.py', 'jcs_6dof.launch.py'):
        assert (share / 'launch' / name).is_file(), name
    marker = install / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file()


def test_ros2_run_path_executes(workspace):
    """<prefix>/lib/takegaki_control/takegaki, found through the index, runs from the install."""
    code = ('import subprocess, os, sys\n'
            'from ament_index_python.packages import get_package_prefix\n'
            f'path = os.path.join(get_package_prefix("{PACKAGE}"), "lib", "{PACKAGE}", '
            '"takegaki")\n'
            'sys.exit(subprocess.run([path, "model", "arm_6dof.urdf", "--json"]).returncode)\n')
    output = _sourced(workspace, code)
    assert '"mass_kg": 9.81' in output


def test_colcon_test_runs_pytest(workspace):
    """`colcon test` runs pytest: more than 0 tests in pytest.xml and in colcon test-result."""
    _run([COLCON, 'test', '--packages-select', PACKAGE, '--pytest-args', '-k', SELECTION],
         cwd=str(workspace))
    junit = workspace / 'build' / PACKAGE / 'pytest.xml'
    assert junit.is_file(), 'colcon did not run pytest (no pytest.xml)'
    suite = ElementTree.parse(junit).getroot()
    if suite.tag == 'testsuites':
        suite = suite[0]
    tests = int(suite.get('tests'))
    assert tests > 0
    assert int(suite.get('failures')) == 0 and int(suite.get('errors')) == 0
    summary = _run([COLCON, 'test-result', '--all', '--verbose'], cwd=str(workspace))
    match = re.search(r'Summary: (\d+) tests, (\d+) errors, (\d+) failures', summary)
    assert match, summary
    assert int(match.group(1)) == tests > 0
    assert match.group(2) == match.group(3) == '0'
