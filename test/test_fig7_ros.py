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

from takegaki_control.analysis.metrics import compute_metrics  # noqa: E402
from takegaki_control.runners.bag_replay import series_from_bag  # noqa: E402
from takegaki_control.runners.inprocess_runner import run_inprocess  # noqa: E402
from takegaki_control.runners.ros_runner import run_ros  # noqa: E402
from takegaki_control.runners.scenario import Scenario  # noqa: E402

pytestmark = pytest.mark.ros

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
FIG7_2 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_2.yaml')
FIG7_6 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_6.yaml')
FIG7_7 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_7.yaml')
FIG7_8 = os.path.join(ROOT, 'config', 'scenarios', 'fig7_8.yaml')
FIG7_8_CT = os.path.join(ROOT, 'config', 'scenarios', 'fig7_8_computed_torque.yaml')
(FIG7_2_DOMAIN, FIG7_6_DOMAIN, FIG7_7_DOMAIN, FIG7_8_DOMAIN,
 COMPUTED_TORQUE_DOMAIN) = domain_range(__file__)[:5]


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


#: The experiment metrics of the crank run that must agree over ROS and in process.
CRANK_METRICS = ('handle_force_max_n', 'handle_force_rms_n', 'crank_turn_time_s',
                 'crank_rate_mean_rad_s', 'crank_rate_cv', 'crank_rate_min_over_mean')


def test_fig7_6_over_ros_gives_the_experiment_metrics_of_its_inprocess_run(tmp_path):
    """fig7_6 over ROS (9 s, past the turn) has the in-process experiment metrics, to 1e-9.

    The bridge publishes the grip constraint force on /crank/grip_wrench, the recorder
    records it and bag replay makes it the handle_force_n column (before, the bag had no
    grip force: handle_force_max_n was None and the run failed its criteria); the crank
    rate of both is the differenced crank reading; and the in-process servo steps at the
    stamps' times, so the emulated run does not drift apart (it did from about 7 s, by
    up to 0.6 N of grip force). Every cycle has a finite grip force in the bag.
    """
    scenario = Scenario.from_file(FIG7_6).variant({'duration_s': 9.0})
    result = run_ros(scenario, str(tmp_path / 'run'), domain_id=FIG7_6_DOMAIN)
    ros = series_from_bag(result.bag_dir, scenario)
    local = run_inprocess(scenario).series
    assert ros['handle_force_n'].shape == (len(ros), 3)
    assert np.all(np.isfinite(ros['handle_force_n']))
    tolerance = scenario.analysis['tolerance']
    over_ros = compute_metrics(ros, tolerance)['run']['experiment']
    in_process = compute_metrics(local, tolerance)['run']['experiment']
    assert over_ros['crank_turn_time_s'] is not None  # a full turn within the 9 s
    for name in CRANK_METRICS:
        assert over_ros[name] is not None, name
        assert abs(over_ros[name] - in_process[name]) <= 1e-9, name
    assert over_ros['handle_force_max_n'] > 1.0


def _adaptive_gains(series, name):
    """(samples, m, m) of one adaptive gain (K1, K2, K3) or (samples, m) of k in a series."""
    return np.asarray(series[name])


def test_fig7_7_over_ros_adapts_k3_as_its_inprocess_run(tmp_path):
    """fig7_7 (K3 adapted, hardware emulated, 1.2 s) over ROS = in process, sample by sample.

    The adaptation rates, Lambda and the initial gains reach the servo node as parameters:
    same times, joint angles, torques and y within 1e-9, and the adapted K3 the servo
    published each cycle equals the in-process one (within 1e-9 of its range), K3 moving.
    """
    scenario = Scenario.from_file(FIG7_7).variant({'duration_s': 1.2})
    assert scenario.servo.adaptive.gamma_beta[2] > 0.0
    ros, local = _same_samples_over_ros(scenario, tmp_path, FIG7_7_DOMAIN)
    k3_ros, k3_local = _adaptive_gains(ros, 'K3'), _adaptive_gains(local, 'K3')
    assert np.ptp(k3_local) > 1e-3  # K3 adapts: rates lost on the way would show
    assert np.max(np.abs(k3_ros - k3_local)) <= 1e-9 * max(1.0, np.ptp(k3_local))


def test_fig7_8_over_ros_adapts_k3_and_k_and_cuts_k3_after_t_half(tmp_path):
    """fig7_8 (K3 and k adapted, K3 cut for t > T/2; 1.2 s) over ROS = in process.

    The run passes T/2 = 0.8 s, so the cut-off acts on both: same samples as in
    process (q, torque, y within 1e-9), the same K3 and k each cycle, K3 frozen after
    T/2 and k still adapting there.
    """
    scenario = Scenario.from_file(FIG7_8).variant({'duration_s': 1.2})
    assert scenario.servo.adaptive.k3_cutoff
    ros, local = _same_samples_over_ros(scenario, tmp_path, FIG7_8_DOMAIN)
    for name in ('K3', 'k'):
        gain_ros, gain_local = _adaptive_gains(ros, name), _adaptive_gains(local, name)
        assert np.ptp(gain_local) > 1e-3, name
        assert np.max(np.abs(gain_ros - gain_local)) <= 1e-9 * max(1.0, np.ptp(gain_local))
    after = ros.t_s > 0.8 + 1e-9
    k3_after = _adaptive_gains(ros, 'K3')[after]
    assert np.max(np.abs(k3_after - k3_after[0])) == 0.0  # cut off: no adaptation after T/2
    assert np.ptp(_adaptive_gains(ros, 'k')[after]) > 0.0


def test_computed_torque_with_an_unknown_payload_over_ros_equals_its_inprocess_run(tmp_path):
    """fig7_8_computed_torque's comparison run (computed torque, 1.0 s) over ROS = in process.

    The servo node runs the computed-torque law from its computed_torque_* parameters
    and the bridge attaches the 2 kg payload the model lacks: same times, joint angles,
    torques and y within 1e-9; the payload shows (the arm drops below the reference).
    """
    scenario = Scenario.from_file(FIG7_8_CT).compared().variant({'duration_s': 1.0})
    assert scenario.servo.computed_torque is not None and scenario.servo.adaptive is None
    assert scenario.raw.get('events')
    ros, local = _same_samples_over_ros(scenario, tmp_path, COMPUTED_TORQUE_DOMAIN)
    assert np.max(np.abs(ros['q'] - ros['y_ref'])) > 0.05  # the unknown payload bends the arm
