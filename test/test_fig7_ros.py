"""fig7_2 over ROS in lock-step gives the samples of its in-process run (issue 10).

The 1981 hardware is emulated by the bridge (amplifier, friction, backlash,
seeded potentiometer noise), the servo differences the readings and the
bridge holds each command one cycle (the computation delay): the same
EmulatedArm and the same Servo as in process, so the same samples. Run
inside ``/work/tools/isolated`` like every DDS test.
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
FIG7_2 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_2.yaml')
FIG7_6 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_6.yaml')
FIG7_2_DOMAIN, FIG7_6_DOMAIN = domain_range(__file__)[:2]


def _same_samples_over_ros(scenario, tmp_path, domain_id):
    """Run ``scenario`` over ROS and in process; assert equal times, q, torque and y.

    Returns:
        tuple: (ROS series, in-process series).
    """
    result = run_ros(scenario, str(tmp_path / 'run'), domain_id=domain_id)
    ros = series_from_bag(result.bag_dir, scenario)
    local = run_inprocess(scenario).series
    assert len(ros) == len(local) == scenario.cycles + 1
    np.testing.assert_allclose(ros.t_s, local.t_s, rtol=0.0, atol=1e-12)
    assert np.max(np.abs(ros['q'] - local['q'])) <= 1e-9
    assert np.max(np.abs(ros['torque'] - local['torque'])) <= 1e-9
    assert np.max(np.abs(ros['y'] - local['y'])) <= 1e-9
    return ros, local


def test_fig7_2_over_ros_equals_its_inprocess_run_sample_by_sample(tmp_path):
    """fig7_2 (hardware emulated, 1 s) over ROS lock-step = in process, sample by sample.

    Same number of samples and times; true joint angles, readings-based velocity and
    torques within 1e-9 (the states cross DDS as float64, the devices and the noise are
    seeded and stepped in the same order).
    """
    scenario = Scenario.from_file(FIG7_2).variant({'duration_s': 1.0})
    assert scenario.devices.enabled('potentiometer')
    assert scenario.computation_delay_cycles == 1
    ros, local = _same_samples_over_ros(scenario, tmp_path, FIG7_2_DOMAIN)
    assert np.max(np.abs(ros['q'] - ros['y_ref'])) > 1e-3  # a move, not a rest


def test_fig7_6_over_ros_with_the_rotor_inertia_matches_its_inprocess_run(tmp_path):
    """fig7_6 (crank, rotor inertia in the bridge, 1.5 s) over ROS = in process, sample by sample.

    The bridge node gets the rotor inertia from its devices parameter; the crank reading
    crosses DDS on its own topic and the servo steps each state with the reading of its
    stamp (issue 10: before, the first state was rejected and cycle k used crank(k-1)).
    Same samples and times (t = 0 included); joint angles, torques, y and the crank angle
    within 1e-9.
    """
    scenario = Scenario.from_file(FIG7_6).variant({'duration_s': 1.5})
    assert scenario.devices.enabled('rotor_inertia')
    ros, local = _same_samples_over_ros(scenario, tmp_path, FIG7_6_DOMAIN)
    assert np.max(np.abs(ros['crank_angle'] - local['crank_angle'])) <= 1e-9
    assert np.ptp(local['crank_angle']) > 1e-2  # the crank turns: a stale reading would show
