"""The launch files (launch/*.launch.py) and the parameter files they start the nodes with.

The first tests read the launch files as text (no ``launch`` needed, no DDS):
each names parameter files, executables and included launch files that
exist, and each parameter file has the bridge and servo sections a launch
needs, with the scenario's initial positions. The last ones import the
launch files with ``launch``/``launch_ros`` (not on the package index; they
are skipped where ``launch`` is not importable) and run one, on its domain (conftest.TEST_DOMAINS).
"""

import ast
import glob
import os
import subprocess
import sys

from conftest import domain_range
import numpy as np
import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH_DIR = os.path.join(ROOT, 'launch')
PARAMS_DIR = os.path.join(ROOT, 'config', 'params')
LAUNCH_FILES = sorted(glob.glob(os.path.join(LAUNCH_DIR, '*.launch.py')))
PARAMS_FILES = sorted(glob.glob(os.path.join(PARAMS_DIR, '*.yaml')))
#: Parameter file -> the scenario it is the ROS form of (same arm, start and duration).
SCENARIOS = {'cacs_si.yaml': 'fig6_5.yaml', 'jcs_si.yaml': 'fig6_4.yaml',
             'cycs_si.yaml': 'fig6_7.yaml'}
DOMAIN_ID = domain_range(__file__)[0]


def _constants(path):
    """The module-level constant assignments of a Python file, without importing it."""
    with open(path, encoding='utf-8') as stream:
        tree = ast.parse(stream.read(), path)
    constants = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(
                node.targets[0], ast.Name):
            try:
                constants[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return constants, tree


def _keyword_strings(tree, keyword):
    """Every string literal passed as ``keyword=`` in a call in the tree."""
    return {item.value.value for item in ast.walk(tree) if isinstance(item, ast.keyword)
            and item.arg == keyword and isinstance(item.value, ast.Constant)}


def _setup_executables():
    constants, _ = _constants(os.path.join(ROOT, 'setup.py'))
    return constants['EXECUTABLES']


def _sections(name):
    with open(os.path.join(PARAMS_DIR, name), encoding='utf-8') as stream:
        document = yaml.safe_load(stream)
    return {node: values['ros__parameters'] for node, values in document.items()}


def test_the_shipped_launch_files():
    """An S.I Ca.C.S. and a 6-DOF launch file ship, next to the generic sim_arm one."""
    names = {os.path.basename(path) for path in LAUNCH_FILES}
    assert {'sim_arm.launch.py', 'cacs_si.launch.py', 'jcs_6dof.launch.py'} <= names


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=os.path.basename)
def test_launch_file_references_exist(path):
    """Its params file, executables and included launch files exist in the package."""
    constants, tree = _constants(path)
    assert constants.get('PACKAGE') == 'takegaki_control'
    params_file = os.path.join(PARAMS_DIR, constants['PARAMS_FILE'])
    assert os.path.isfile(params_file), params_file
    assert {'bridge', 'servo'} <= set(_sections(constants['PARAMS_FILE']))
    started = _keyword_strings(tree, 'executable')
    assert started == set(constants.get('EXECUTABLES', ())), 'EXECUTABLES lists every Node'
    executables = _setup_executables()
    for name in started:
        assert name in executables, name
        assert os.access(os.path.join(ROOT, 'resource', 'lib', name), os.X_OK), name
    for name in constants.get('INCLUDES', ()):
        assert os.path.isfile(os.path.join(LAUNCH_DIR, name)), name
    assert started or constants.get('INCLUDES'), 'the file starts or includes something'


def test_setup_installs_the_launch_files():
    """setup.py installs launch/*.launch.py into share/takegaki_control/launch."""
    with open(os.path.join(ROOT, 'setup.py'), encoding='utf-8') as stream:
        text = stream.read()
    assert "os.path.join('share', PACKAGE, 'launch'), sorted(glob('launch/*.launch.py'))" in text


@pytest.mark.parametrize('path', PARAMS_FILES, ids=os.path.basename)
def test_params_file_is_a_whole_run(path):
    """Bridge and servo sections: one arm, an initial position per joint, a duration, lock-step."""
    from takegaki_control.resources import config_path
    from takegaki_control.model.robot_model import RobotModel
    sections = _sections(os.path.basename(path))
    bridge, servo = sections['bridge'], sections['servo']
    assert bridge['urdf_path'] == servo['urdf_path']
    model = RobotModel.from_urdf(config_path('urdf', bridge['urdf_path']))
    assert len(bridge['initial_positions']) == model.dof
    assert bridge['duration_s'] > 0.0, 'the bridge ends the launch'
    assert bridge['lockstep'] is True and servo['lockstep'] is True


@pytest.mark.parametrize('path', PARAMS_FILES, ids=os.path.basename)
def test_params_file_is_accepted_by_the_servo_and_the_bridge(path):
    """Each section validates as its node validates it at start-up (a refused file stops a launch).

    The servo section goes through the servo's own readers (a relative
    ``delta`` without ``apply_delta`` is refused there), the bridge section
    through ``BridgeConfig.from_parameters``.
    """
    from sim_bridge.bridge_config import BridgeConfig
    from takegaki_control.ros.servo_parameters import (coerce_parameter,
                                                       config_from_parameters,
                                                       model_from_parameters)
    sections = _sections(os.path.basename(path))
    servo = {name: coerce_parameter(name, value) for name, value in sections['servo'].items()
             if name != 'use_sim_time'}
    config_from_parameters(servo, model_from_parameters(servo)[1])
    BridgeConfig.from_parameters(sections['bridge'])


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_params_file_starts_as_its_scenario(name):
    """The bridge section starts where `takegaki run` of the scenario starts, for as long."""
    from takegaki_control.runners.ros_parameters import bridge_parameters
    from takegaki_control.runners.scenario import Scenario
    scenario = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', SCENARIOS[name]))
    expected = bridge_parameters(scenario)
    bridge = _sections(name)['bridge']
    np.testing.assert_allclose(bridge['initial_positions'], expected['initial_positions'],
                               atol=1e-12)
    for key in ('period_s', 'physics_step_s', 'duration_s', 'publish_velocity'):
        assert bridge[key] == expected[key], key


# -- with launch / launch_ros -------------------------------------------------------------

def _launch_importable():
    try:
        import launch  # noqa: F401
        import launch_ros  # noqa: F401
    except ImportError:
        return False
    return True


needs_launch = pytest.mark.skipif(
    not _launch_importable(),
    reason='launch/launch_ros are not importable (they are not on the package index; '
           'source a ROS 2 Jazzy installation to run these)')


@needs_launch
@pytest.mark.parametrize('path', LAUNCH_FILES, ids=os.path.basename)
def test_generate_launch_description(path):
    """generate_launch_description() loads and declares params_file, record, use_sim_time."""
    from launch.launch_description_sources import get_launch_description_from_python_launch_file
    description = get_launch_description_from_python_launch_file(path)
    names = {argument.name for argument in description.get_launch_arguments()}
    assert {'params_file', 'record', 'use_sim_time', 'bag_dir'} <= names


@needs_launch
def test_sim_arm_shuts_down_when_the_bridge_exits():
    """sim_arm.launch.py registers OnProcessExit(bridge) -> Shutdown."""
    from launch.actions import RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.launch_description_sources import get_launch_description_from_python_launch_file
    description = get_launch_description_from_python_launch_file(
        os.path.join(LAUNCH_DIR, 'sim_arm.launch.py'))
    handlers = [entity.event_handler for entity in description.entities
                if isinstance(entity, RegisterEventHandler)]
    assert any(isinstance(handler, OnProcessExit) for handler in handlers)


_LAUNCH_SCRIPT = """
import sys
import launch
from launch.launch_description_sources import PythonLaunchDescriptionSource
path, *arguments = sys.argv[1:]
service = launch.LaunchService(argv=arguments, noninteractive=True)
service.include_launch_description(launch.actions.IncludeLaunchDescription(
    PythonLaunchDescriptionSource(path),
    launch_arguments=[tuple(a.split(':=', 1)) for a in arguments]))
sys.exit(service.run())
"""


@needs_launch
@pytest.mark.ros
def test_launch_runs_and_records(tmp_path):
    """sim_arm with cacs_si (0.2 s) and record:=true: exits 0, the bag starts at the start pose."""
    from takegaki_control.bag import bag_info, read_bag
    sections = _sections('cacs_si.yaml')
    sections['bridge']['duration_s'] = 0.2
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump(
        {node: {'ros__parameters': values} for node, values in sections.items()}))
    bag_dir = tmp_path / 'bag'
    environment = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(
        [sys.executable, '-c', _LAUNCH_SCRIPT, os.path.join(LAUNCH_DIR, 'sim_arm.launch.py'),
         f'params_file:={params}', 'record:=true', f'bag_dir:={bag_dir}'],
        env=environment, cwd=str(tmp_path), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert bag_info(bag_dir).topic_message_counts['/joint_states'] == 201
    first = next(message for _, _, message in read_bag(bag_dir, topics=['/joint_states']))
    np.testing.assert_allclose(first.position, sections['bridge']['initial_positions'])
