"""Tests of takegaki_control.ros.node_runtime: parameter services over DDS, run_node.

The start-up tests run each node's executable with a bad start-up input
(domains of this file's range, or an invalid ROS_DOMAIN_ID; no DDS traffic).
"""

import os
import signal
import subprocess
import sys
import time

from conftest import domain_range
from node_processes import node_environment
import pytest
from rcl_interfaces.msg import Parameter as ParameterMessage
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from takegaki_control.errors import ConfigError, EXIT_CONFIG_ERROR, EXIT_OK
from takegaki_control.ros.node_runtime import (domain_id_problem, GuardedParameterService,
                                               MAX_DOMAIN_ID, one_line, params_file_problem,
                                               run_node)

DOMAIN_IDS = domain_range(__file__)
DOMAIN_ID = DOMAIN_IDS[0]
WAIT_S = 20.0
START_UP_TIMEOUT_S = 90.0
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_a_malformed_parameter_is_rejected_and_the_node_keeps_serving():
    """A value of unknown type gets successful: false with a reason; the rest still apply."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('guarded', context=context, start_parameter_services=False)
        GuardedParameterService(node)
        node.declare_parameter('gain', 1.0)
        caller = rclpy.create_node('caller', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(caller)

        def call(service_type, name, parameters):
            client = caller.create_client(service_type, f'/guarded/{name}')
            assert client.wait_for_service(timeout_sec=WAIT_S)
            future = client.call_async(service_type.Request(parameters=parameters))
            deadline = time.monotonic() + WAIT_S
            while not future.done() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            assert future.done(), 'no response'
            return future.result()

        malformed = ParameterMessage(name='gain', value=ParameterValue(type=77))
        valid = ParameterMessage(name='gain', value=ParameterValue(type=3, double_value=2.5))
        results = call(SetParameters, 'set_parameters', [malformed, valid]).results
        assert [r.successful for r in results] == [False, True]
        assert 'gain' in results[0].reason and '77' in results[0].reason
        assert node.get_parameter('gain').value == 2.5
        result = call(SetParametersAtomically, 'set_parameters_atomically',
                      [valid, malformed]).result
        assert not result.successful and '77' in result.reason
        valid.value.double_value = 4.0
        result = call(SetParametersAtomically, 'set_parameters_atomically', [valid]).result
        assert result.successful
        assert node.get_parameter('gain').value == 4.0
    finally:
        rclpy.shutdown(context=context)


# -- start-up checks of run_node -----------------------------------------------------------

@pytest.mark.parametrize('text', ['300', '233', '-1', 'abc', '5x', '1e2'])
def test_a_domain_id_the_middleware_cannot_use_is_named_with_the_range(text):
    """ROS_DOMAIN_ID outside 0-101 or not a whole number: a reason quoting it and the range."""
    reason = domain_id_problem({'ROS_DOMAIN_ID': text})
    assert reason is not None and repr(text) in reason and f'0-{MAX_DOMAIN_ID}' in reason


@pytest.mark.parametrize('text', ['', '0', '42', '101', str(MAX_DOMAIN_ID)])
def test_a_usable_domain_id_passes(text):
    """Unset, empty and 0-101 are accepted (empty is the middleware's default domain)."""
    assert domain_id_problem({'ROS_DOMAIN_ID': text}) is None
    assert domain_id_problem({}) is None


def test_a_missing_params_file_is_named(tmp_path):
    """--params-file naming no file (or nothing) inside --ros-args gives a reason with the path."""
    present = tmp_path / 'p.yaml'
    present.write_text('{}\n')
    missing = str(tmp_path / 'missing.yaml')
    assert params_file_problem(['x', '--ros-args', '--params-file', str(present)]) is None
    assert missing in params_file_problem(['x', '--ros-args', '--params-file', str(present),
                                           '--params-file', missing])
    assert 'expected the path' in params_file_problem(['x', '--ros-args', '--params-file'])
    assert params_file_problem(['x', '--params-file', missing]) is None  # not a ROS argument


def test_one_line_drops_rcl_source_locations():
    """The source locations rcl appends (', at /src/x.c:12') go; the rest stays, on one line."""
    text = one_line(RuntimeError("Couldn't parse params file: 'x'.\nError: bad, "
                                 'at /p/parse.c:818, at /p/rcl/arguments.c:415'))
    assert text == "Couldn't parse params file: 'x'. Error: bad"


@pytest.fixture
def restored_signals():
    """Restore the SIGINT/SIGTERM handlers run_node installs in this process."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for signum, handler in saved.items():
        signal.signal(signum, handler)


def test_run_node_turns_a_configuration_error_into_exit_2(monkeypatch, restored_signals, capfd):
    """A ConfigError from make_node: exit 2, a 'not starting' line naming the field, rclpy down."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(DOMAIN_ID))

    def make_node():
        raise ConfigError('gains.W', -1.0, 'expected > 0')

    code = run_node('probe', make_node, lambda node, stop: pytest.fail('spun'), args=['probe'])
    assert code == EXIT_CONFIG_ERROR
    err = capfd.readouterr().err
    assert 'not starting: gains.W: expected > 0' in err and 'Traceback' not in err
    assert not rclpy.ok()


def test_run_node_returns_the_spin_status_and_0_on_ctrl_c(monkeypatch, restored_signals):
    """The spin's status is the exit status; KeyboardInterrupt inside it gives 0; rclpy down."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(DOMAIN_ID))
    made = []

    def make_node():
        made.append(rclpy.create_node('probe'))
        return made[-1]

    def interrupted(node, stop):
        raise KeyboardInterrupt

    assert run_node('probe', make_node, lambda node, stop: 7, args=['probe']) == 7
    assert not rclpy.ok()
    assert run_node('probe', make_node, interrupted, args=['probe']) == EXIT_OK
    assert not rclpy.ok() and len(made) == 2


NODE_MODULES = ('takegaki_control.ros.servo_node', 'takegaki_control.ros.recorder_node',
                'sim_bridge.bridge_node')
START_UP_CASES = {  # name: (ROS_DOMAIN_ID, extra ROS arguments, phrase of the reason)
    'missing params file': (str(DOMAIN_IDS[1]), ['--params-file', '/nonexistent/params.yaml'],
                            '--params-file /nonexistent/params.yaml: no such file'),
    'malformed params file': (str(DOMAIN_IDS[2]), ['--params-file', '{malformed}'],
                              "Couldn't parse params"),
    'domain 300': ('300', [], "ROS_DOMAIN_ID='300'"),
    'domain -1': ('-1', [], "ROS_DOMAIN_ID='-1'"),
    'domain abc': ('abc', [], "ROS_DOMAIN_ID='abc'"),
}


@pytest.fixture(scope='module')
def start_up_runs(tmp_path_factory):
    """Each node started with each bad start-up input, side by side; (exit code, stderr)."""
    tmp_path = tmp_path_factory.mktemp('start_up')
    malformed = tmp_path / 'malformed.yaml'
    malformed.write_text('servo:\n  ros__parameters: [1, 2\n')
    processes = {}
    for module in NODE_MODULES:
        for case, (domain, extra, _) in START_UP_CASES.items():
            env = node_environment(DOMAIN_ID)
            env['ROS_DOMAIN_ID'] = domain
            stderr = open(tmp_path / f'{module}_{case}.stderr'.replace(' ', '_'), 'w+')
            command = [sys.executable, '-m', module, '--ros-args',
                       '-p', f'output_dir:={tmp_path / case.replace(" ", "_")}']
            command += [arg.format(malformed=malformed) for arg in extra]
            processes[module, case] = (subprocess.Popen(
                command, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=stderr), stderr)
    results = {}
    for key, (process, stderr) in processes.items():
        try:
            code = process.wait(timeout=START_UP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            code = process.wait()
        stderr.seek(0)
        results[key] = (code, stderr.read())
        stderr.close()
    return results


@pytest.mark.parametrize('case', list(START_UP_CASES))
@pytest.mark.parametrize('module', NODE_MODULES)
def test_every_node_refuses_a_bad_start_up_with_exit_2_and_a_reason(start_up_runs, module, case):
    """Missing or malformed --params-file, ROS_DOMAIN_ID 300, -1 or abc: exit 2, a reason.

    Before, the servo and recorder died with an RCLError traceback (exit 1),
    domain 300 failed inside the middleware with exit 1, and -1 silently ran
    on domain 0.
    """
    code, stderr = start_up_runs[module, case]
    assert code == EXIT_CONFIG_ERROR, stderr
    assert 'not starting: ' in stderr and START_UP_CASES[case][2] in stderr, stderr
    assert 'Traceback' not in stderr


def test_the_nodes_use_no_private_rclpy_hook():
    """Parameter services, declarations and callbacks go through rclpy's public API only.

    Before, the servo's and the guarded parameter services overrode rclpy's
    private ``ParameterService._set_parameters_callback`` and the servo read
    ``Node._parameter_overrides``.
    """
    import inspect
    import re

    from rclpy.parameter_service import ParameterService
    from takegaki_control.ros import node_runtime, recorder_node, servo_node

    assert not issubclass(GuardedParameterService, ParameterService)
    for module in (node_runtime, servo_node, recorder_node):
        source = inspect.getsource(module)
        for private in ('_set_parameters_callback', '_parameter_overrides',
                        '_set_parameters_atomically_callback'):
            # (the public add_on_set_parameters_callback ... end the same way)
            assert not re.search(rf'(?<![A-Za-z]){private}', source), (module.__name__, private)


def test_declare_table_takes_values_typed_otherwise_in_the_declared_type():
    """Integer overrides of a double and a double array are declared as doubles; a string fails.

    As ``W: [30, 30, 30, 5]`` in a params file or ``flush_period_s:=1`` on the
    command line; a value of no usable type stops the start naming the parameter.
    """
    from rclpy.parameter import Parameter
    from takegaki_control.errors import ConfigTypeError
    from takegaki_control.ros.node_runtime import declare_table
    from takegaki_control.ros.parameter_table import ParameterSpec, ParameterTable

    table = ParameterTable((
        ParameterSpec('period_s', 'double', 0.5, 's', 'a period', minimum=0.0),
        ParameterSpec('gains', 'double_array', [], '', 'gains'),
        ParameterSpec('name', 'string', 'a', '', 'a name', apply='startup')), 'test node')
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('declared', context=context, parameter_overrides=[
            Parameter('period_s', value=2), Parameter('gains', value=[1, 2])])
        values = declare_table(node, table)
        assert values == {'period_s': 2.0, 'gains': [1.0, 2.0], 'name': 'a'}
        assert node.get_parameter('period_s').type_ == Parameter.Type.DOUBLE
        assert node.get_parameter('gains').type_ == Parameter.Type.DOUBLE_ARRAY
        assert node.describe_parameter('name').read_only
        bad = rclpy.create_node('refused', context=context, parameter_overrides=[
            Parameter('period_s', value='soon')])
        with pytest.raises(ConfigTypeError) as error:
            declare_table(bad, table)
        assert error.value.field == 'period_s'
    finally:
        rclpy.shutdown(context=context)


def test_a_read_only_empty_array_is_declared_with_its_value_then_read_only():
    """A start-up integer array with default [] holds [], one integer or a list, and is read-only.

    An empty list has no inferable type: the table declares the type, sets
    the value, and only then makes the parameter read-only
    (``cpu_affinity:=1`` as ros2_control reads it gives [1]).
    """
    from rclpy.parameter import Parameter
    from takegaki_control.ros.node_runtime import declare_table
    from takegaki_control.ros.parameter_table import ParameterSpec, ParameterTable

    table = ParameterTable((ParameterSpec('cpus', 'integer_array', [], '', 'cpus', minimum=0,
                                          apply='startup'),), 'test node')
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        for name, overrides, expected in (('none', [], []),
                                          ('one', [Parameter('cpus', value=1)], [1]),
                                          ('list', [Parameter('cpus', value=[2, 0])], [0, 2])):
            node = rclpy.create_node(name, context=context, parameter_overrides=overrides)
            assert sorted(declare_table(node, table)['cpus']) == expected
            assert node.get_parameter('cpus').type_ == Parameter.Type.INTEGER_ARRAY
            assert node.describe_parameter('cpus').read_only
            result = node.set_parameters([Parameter('cpus', Parameter.Type.INTEGER_ARRAY, [3])])
            assert not result[0].successful and 'read-only' in result[0].reason
    finally:
        rclpy.shutdown(context=context)


def test_start_up_objects_are_frozen_out_of_the_collectors_reach():
    """freeze_start_up_objects collects, then freezes all that is alive: collections skip it."""
    import gc

    from takegaki_control.ros.node_runtime import freeze_start_up_objects

    kept = [[index] for index in range(1000)]  # objects start-up left alive
    try:
        frozen = freeze_start_up_objects()
        assert frozen == gc.get_freeze_count() >= len(kept)
        collected_ids = {id(item) for item in gc.get_objects()}  # what a collection scans
        assert gc.is_tracked(kept[0]) and not any(id(item) in collected_ids for item in kept)
    finally:
        gc.unfreeze()
