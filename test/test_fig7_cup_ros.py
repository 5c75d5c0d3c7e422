"""A cup scenario (fig7_3) over ROS in lock-step gives the samples of its in-process run.

The bridge emulates the 1981 hardware, the drives' rotor inertia and the cup
(a payload event at the hand, moving with the rotors); the servo differences
the readings, the bridge holds each command one cycle. The same EmulatedArm
and Servo as in process, so the same samples, and the same cup columns
(computed from the bag's true joint states). Run inside
``/work/tools/isolated`` like every DDS test.
"""

import os

from conftest import domain_range, ROOT
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from takegaki_control.runners.bag_replay import series_from_bag  # noqa: E402
from takegaki_control.runners.inprocess_runner import run_inprocess  # noqa: E402
from takegaki_control.runners.ros_runner import run_ros  # noqa: E402
from takegaki_control.runners.scenario import Scenario  # noqa: E402

pytestmark = pytest.mark.ros

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
FIG7_3 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_3.yaml')
FIG7_3_DOMAIN = domain_range(__file__)[0]


def test_fig7_3_over_ros_with_the_cup_equals_its_inprocess_run_sample_by_sample(tmp_path):
    """fig7_3 (cup payload, rotor inertia, hardware emulated, 1.5 s) over ROS = in process.

    Same number of samples and times; true joint angles, torques, y and the cup's
    liquid tilt within 1e-9 (the states cross DDS as float64, the devices, the noise and
    the payload are seeded and stepped in the same order).
    """
    scenario = Scenario.from_file(FIG7_3).variant({'duration_s': 1.5})
    assert scenario.devices.enabled('rotor_inertia') and len(scenario.events.events) == 1
    result = run_ros(scenario, str(tmp_path / 'run'), domain_id=FIG7_3_DOMAIN)
    ros = series_from_bag(result.bag_dir, scenario)
    local = run_inprocess(scenario).series
    assert len(ros) == len(local) == scenario.cycles + 1
    np.testing.assert_allclose(ros.t_s, local.t_s, rtol=0.0, atol=1e-12)
    for column in ('q', 'torque', 'y', 'cup_tilt_rad'):
        assert np.max(np.abs(ros[column] - local[column])) <= 1e-9, column
    assert np.max(local['cup_tilt_rad']) > 1e-3  # the cup moves: a tilt to compare
    assert np.max(np.abs(local['q'] - local['q'][0])) > 1e-2
