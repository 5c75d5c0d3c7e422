"""Real-time settings of a node process (takegaki_control.ros.realtime_process), without ROS."""

import json
import os
import struct
import subprocess
import sys

from conftest import ROOT
import pytest
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.ros import realtime_process
from takegaki_control.ros.realtime_process import (cpu_affinity, cpu_dma_latency,
                                                   realtime_priority, request_cpu_latency,
                                                   use_cpu_affinity, use_realtime_priority)


@pytest.mark.parametrize('value', [0, 1, 50, 99])
def test_priorities_0_to_99_are_taken(value):
    """realtime_priority takes the SCHED_FIFO range 1-99 and 0 (the default scheduler)."""
    assert realtime_priority(value) == value


@pytest.mark.parametrize('value, error', [(100, ConfigError), (-1, ConfigError),
                                          (True, ConfigTypeError), ('50', ConfigTypeError),
                                          (50.0, ConfigTypeError)])
def test_a_bad_priority_is_refused_naming_the_field(value, error):
    """Out of 0-99 or not an integer: refused, naming the parameter (or the caller's field)."""
    with pytest.raises(error) as caught:
        realtime_priority(value)
    assert caught.value.field == 'realtime_priority'
    with pytest.raises(error) as caught:
        realtime_priority(value, field='--realtime-priority')
    assert caught.value.field == '--realtime-priority'


@pytest.mark.parametrize('value, error', [(-2, ConfigError), (1000001, ConfigError),
                                          (False, ConfigTypeError), (0.5, ConfigTypeError)])
def test_a_bad_cpu_latency_is_refused_naming_the_field(value, error):
    """cpu_dma_latency_us takes -1 (no request) to 1 s in us; anything else names the field."""
    assert [cpu_dma_latency(v) for v in (-1, 0, 1000000)] == [-1, 0, 1000000]
    with pytest.raises(error) as caught:
        cpu_dma_latency(value)
    assert caught.value.field == 'cpu_dma_latency_us'


def test_a_cpu_latency_request_writes_the_bound_and_holds_it_open(tmp_path):
    """The request is the bound as a native int32 written to the device, held by an open fd."""
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    fd, problem = request_cpu_latency(0, device=str(device))
    try:
        assert problem is None and fd is not None
        os.fstat(fd)  # still open: closing it would end the request
        assert struct.unpack('=i', device.read_bytes()) == (0,)
    finally:
        os.close(fd)
    assert request_cpu_latency(-1, device=str(device)) == (None, None)


def test_an_unavailable_latency_device_is_a_reason_not_an_error(tmp_path):
    """No device (or no access): no request, and a reason naming the device."""
    missing = str(tmp_path / 'absent')
    fd, problem = request_cpu_latency(0, device=missing)
    assert fd is None
    assert missing in problem and 'usual wake-up latency' in problem


def test_priority_0_leaves_the_scheduler_alone(monkeypatch):
    """realtime_priority 0 never calls the scheduler."""
    def refuse(*args):
        raise AssertionError('sched_setscheduler called')
    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    assert use_realtime_priority(0) is None


@pytest.mark.skipif(not hasattr(os, 'sched_setscheduler'), reason='Linux scheduler API')
def test_a_refused_priority_is_a_reason_and_changes_no_thread(monkeypatch):
    """Without permission: a reason naming what is needed; threads already moved go back."""
    calls = []

    def refuse_the_second(thread_id, policy, param):
        calls.append((thread_id, policy))
        if len(calls) == 2:
            raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'sched_setscheduler', refuse_the_second)
    monkeypatch.setattr(os, 'listdir', lambda path: ['11', '12', '13'])
    problem = use_realtime_priority(40)
    assert 'not permitted' in problem and 'ulimit -r >= 40' in problem
    assert calls == [(11, os.SCHED_FIFO), (12, os.SCHED_FIFO), (11, os.SCHED_OTHER)]


_CHILD = """
import json, os, sys, threading
sys.path.insert(0, sys.argv[1])
from takegaki_control.ros.realtime_process import use_realtime_priority
event = threading.Event()
before = threading.Thread(target=event.wait)
before.start()
problem = use_realtime_priority(1)
after = threading.Thread(target=event.wait)
after.start()
policies = [[os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority]
            for t in os.listdir('/proc/self/task')]
event.set()
print(json.dumps({'problem': problem, 'policies': policies}))
"""


@pytest.mark.skipif(not os.path.isdir('/proc/self/task'), reason='Linux threads')
def test_every_thread_takes_the_priority_and_later_threads_inherit_it():
    """Every thread of a process, started before or after, runs SCHED_FIFO 1 once asked.

    In a child process; where it may not, the reason is given and every
    thread keeps SCHED_OTHER.
    """
    result = json.loads(subprocess.run([sys.executable, '-c', _CHILD, ROOT], check=True,
                                       capture_output=True, text=True).stdout)
    policies = result['policies']
    assert len(policies) >= 3  # main, the two threads (and any a library started)
    if result['problem'] is None:
        assert policies == [[os.SCHED_FIFO, 1]] * len(policies)
    else:
        assert 'not permitted' in result['problem']
        assert all(policy == os.SCHED_OTHER for policy, _ in policies)


def test_cpu_affinity_takes_cpu_numbers_or_one_number():
    """cpu_affinity takes a list of CPU numbers (sorted, once each), one number, or [] (any)."""
    assert cpu_affinity(1) == [1]
    assert cpu_affinity([3, 0, 3]) == [0, 3]
    assert cpu_affinity([]) == []


@pytest.mark.parametrize('value, error', [(-1, ConfigError), ([0, -2], ConfigError),
                                          ('1', ConfigTypeError), ([1.0], ConfigTypeError),
                                          (True, ConfigTypeError), ([True], ConfigTypeError),
                                          (None, ConfigTypeError)])
def test_a_bad_cpu_affinity_is_refused_naming_the_field(value, error):
    """A negative, non-integer or non-list CPU value is refused, naming the parameter."""
    with pytest.raises(error) as caught:
        cpu_affinity(value)
    assert caught.value.field == 'cpu_affinity'


def test_an_empty_cpu_affinity_leaves_the_threads_alone(monkeypatch):
    """cpu_affinity [] never calls sched_setaffinity."""
    def refuse(*args):
        raise AssertionError('sched_setaffinity called')
    monkeypatch.setattr(os, 'sched_setaffinity', refuse, raising=False)
    assert use_cpu_affinity([]) is None


@pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux affinity API')
def test_a_cpu_outside_the_allowed_set_is_a_reason_and_pins_nothing(monkeypatch):
    """A CPU the process may not use: a reason naming it and the allowed set; no thread moved."""
    def refuse(*args):
        raise AssertionError('sched_setaffinity called')
    monkeypatch.setattr(os, 'sched_getaffinity', lambda pid: {0, 1})
    monkeypatch.setattr(os, 'sched_setaffinity', refuse)
    problem = use_cpu_affinity([1, 5])
    assert '[5] not available' in problem and '[0, 1]' in problem


@pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux affinity API')
def test_a_failed_pinning_is_a_reason_and_puts_the_threads_back(monkeypatch):
    """If pinning one thread fails, the threads already pinned get their old CPUs back."""
    masks = {11: {0, 1}, 12: {0, 1}, 13: {0, 1}}
    calls = []

    def set_affinity(thread_id, cpus):
        calls.append((thread_id, set(cpus)))
        if thread_id == 12 and set(cpus) == {1}:
            raise OSError(22, 'Invalid argument')
        masks[thread_id] = set(cpus)
    monkeypatch.setattr(os, 'sched_getaffinity', lambda pid: set(masks.get(pid, {0, 1})))
    monkeypatch.setattr(os, 'sched_setaffinity', set_affinity)
    monkeypatch.setattr(os, 'listdir', lambda path: ['11', '12', '13'])
    problem = use_cpu_affinity([1])
    assert 'cannot pin to CPU(s) [1] (Invalid argument)' in problem
    assert masks == {11: {0, 1}, 12: {0, 1}, 13: {0, 1}}
    assert calls[:2] == [(11, {1}), (12, {1})] and (13, {1}) not in calls


_PINNED_CHILD = """
import json, os, sys, threading
sys.path.insert(0, sys.argv[1])
from takegaki_control.ros.realtime_process import use_cpu_affinity
event = threading.Event()
before = threading.Thread(target=event.wait)
before.start()
cpu = max(os.sched_getaffinity(0))
problem = use_cpu_affinity([cpu])
after = threading.Thread(target=event.wait)
after.start()
masks = [sorted(os.sched_getaffinity(int(t))) for t in os.listdir('/proc/self/task')]
event.set()
print(json.dumps({'problem': problem, 'cpu': cpu, 'masks': masks}))
"""


@pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux affinity API')
def test_every_thread_is_pinned_and_later_threads_inherit_it():
    """Every thread of a process, started before or after, runs on the one CPU it was pinned to."""
    result = json.loads(subprocess.run([sys.executable, '-c', _PINNED_CHILD, ROOT], check=True,
                                       capture_output=True, text=True).stdout)
    assert result['problem'] is None
    assert len(result['masks']) >= 3
    assert result['masks'] == [[result['cpu']]] * len(result['masks'])


def test_the_node_parameters_are_declared_alike_by_both_nodes():
    """Servo and bridge declare the same startup parameters, of the module's types and defaults."""
    from sim_bridge.bridge_config import BridgeConfig, PARAMETERS as BRIDGE
    from takegaki_control.ros.servo_parameters import PARAMETERS as SERVO
    for table in (BRIDGE, SERVO):
        specs = {spec.name: spec for spec in table if spec.name in realtime_process.PARAMETERS}
        assert sorted(specs) == sorted(realtime_process.PARAMETERS)
        for name, spec in specs.items():
            declared = realtime_process.PARAMETERS[name]
            assert (spec.value_type, spec.default, spec.apply) == (
                declared['type'], declared['default'], 'startup')
    config = BridgeConfig.from_parameters({})
    assert (config.realtime_priority, config.cpu_dma_latency_us, config.cpu_affinity) == (
        0, -1, [])
    assert BridgeConfig.from_parameters({'cpu_affinity': [1, 0]}).cpu_affinity == [0, 1]
    with pytest.raises(ConfigError) as caught:
        BridgeConfig.from_parameters({'cpu_affinity': [-1]})
    assert caught.value.field == 'cpu_affinity'
    with pytest.raises(ConfigError) as caught:
        BridgeConfig.from_parameters({'realtime_priority': 120})
    assert caught.value.field == 'realtime_priority'
    with pytest.raises(ConfigError) as caught:
        BridgeConfig.from_parameters({'cpu_dma_latency_us': -5})
    assert caught.value.field == 'cpu_dma_latency_us'
