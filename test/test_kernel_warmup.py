"""The ROS runner compiles the servo's kernels before it starts a node (issue 10).

With a cold numba cache the servo node's first cycle compiled them (17.6 s for
fig7_6), past the bridge's lock-step timeout: the missing-command policy acted
and the run over ROS left its in-process twin from cycle 1.
"""

import os
import subprocess
import sys

import pytest

from takegaki_control.errors import InputError
from takegaki_control.runners import kernel_warmup, ros_runner
from takegaki_control.runners.scenario import Scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIG7_6 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_6.yaml')


def _cached_kernels(cache_dir):
    return [name for _, _, names in os.walk(cache_dir) for name in names
            if name.endswith('.nbc')]


def test_warm_kernels_fill_an_empty_kernel_cache(tmp_path):
    """warm_kernels of fig7_6 in a process with an empty numba cache leaves compiled kernels.

    A node started afterwards with the same cache loads them instead of compiling.
    """
    cache_dir = tmp_path / 'numba'
    code = ('import sys\n'
            'from takegaki_control.runners.kernel_warmup import warm_kernels\n'
            'from takegaki_control.runners.scenario import Scenario\n'
            'sys.exit(0 if warm_kernels(Scenario.from_file(sys.argv[1])) else 3)\n')
    environment = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    subprocess.run([sys.executable, '-c', code, FIG7_6], check=True, env=environment,
                   cwd=ROOT, timeout=300)
    assert _cached_kernels(cache_dir)


def test_warm_kernels_report_a_state_the_servo_refuses(monkeypatch):
    """A state the servo refuses (InputError) ends the warm-up with False, not an error."""
    def refuse(self, *args, **kwargs):
        raise InputError('joint_states.position', None, 'refused')

    monkeypatch.setattr(kernel_warmup.Servo, 'step', refuse)
    assert kernel_warmup.warm_kernels(Scenario.from_file(FIG7_6)) is False


def test_the_ros_runner_warms_the_kernels_before_it_starts_a_node(tmp_path, monkeypatch):
    """run_ros calls warm_kernels on the scenario before the first node process starts."""
    calls = []

    class _Started(Exception):
        pass

    def fake_node(name, *args, **kwargs):
        calls.append(('node', name))
        raise _Started()

    monkeypatch.setattr(ros_runner, 'warm_kernels', lambda s: calls.append(('warm', s.name)))
    monkeypatch.setattr(ros_runner, 'NodeProcess', fake_node)
    with pytest.raises(_Started):
        ros_runner._run_ros(Scenario.from_file(FIG7_6), str(tmp_path / 'run'), False, 0,
                            'bag', 'python', None, None, ros_runner.REALTIME_PRIORITY)
    assert calls == [('warm', 'fig7_6'), ('node', 'recorder')]
