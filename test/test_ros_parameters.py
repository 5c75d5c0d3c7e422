"""A scenario as node parameters (takegaki_control.runners.ros_parameters), without ROS or DDS."""

import os

from conftest import ROOT
import pybullet
import pytest
from takegaki_control.runners.ros_parameters import (bridge_parameters, node_parameters,
                                                     realtime_cpu_affinity)
from takegaki_control.runners.scenario import Scenario

FIG6_2 = os.path.join(ROOT, 'config', 'scenarios', 'fig6_2.yaml')


def test_parameters_start_no_physics_engine(monkeypatch, tmp_path):
    """The joint order comes from the URDF reader: no PyBullet client is started for it."""
    def refuse(*args, **kwargs):
        raise AssertionError('a PyBullet client was started')
    monkeypatch.setattr(pybullet, 'connect', refuse)
    scenario = Scenario.from_file(FIG6_2)
    parameters = node_parameters(scenario, str(tmp_path / 'bag'))
    assert parameters['bridge']['initial_positions'] == [
        float(v) for v in scenario.initial_positions]
    assert set(parameters) == {'bridge', 'servo', 'recorder'}


def test_initial_positions_follow_the_urdf_order(tmp_path):
    """A chain listed in another order than the URDF's gets its positions reordered by name."""
    scenario = Scenario.from_file(FIG6_2).variant(
        {'arm': {'initial_positions': [0.1, 0.2, 0.3, 0.4]}})
    names = scenario.model.joint_names
    reversed_model = type('Model', (), {'joint_names': tuple(reversed(names)),
                                        'tip_link': scenario.model.tip_link})()
    reordered = type('Scenario', (), {'model': reversed_model, 'urdf_path': scenario.urdf_path,
                                      'initial_positions': [0.4, 0.3, 0.2, 0.1]})()
    from takegaki_control.runners.ros_parameters import initial_positions_urdf_order
    assert initial_positions_urdf_order(reordered) == pytest.approx([0.1, 0.2, 0.3, 0.4])
    assert bridge_parameters(scenario)['initial_positions'] == pytest.approx(
        [0.1, 0.2, 0.3, 0.4])


def test_the_bridge_simulates_arm_plant_urdf_and_the_servo_models_arm_urdf(tmp_path):
    """Over ROS too the bridge loads arm.plant_urdf and the servo node arm.urdf."""
    from takegaki_control.runners.ros_parameters import servo_node_parameters
    from takegaki_control.sweeps.plant_urdf import scaled_mass_urdf

    nominal = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', 'fig6_2.yaml'))
    heavy = tmp_path / 'heavy.urdf'
    heavy.write_text(scaled_mass_urdf(nominal.urdf_path, {'link4': 1.2}), encoding='utf-8')
    loaded = nominal.variant({'arm': {'plant_urdf': str(heavy)}})
    assert bridge_parameters(loaded)['urdf_path'] == str(heavy)
    assert servo_node_parameters(loaded)['urdf_path'] == nominal.urdf_path
    assert bridge_parameters(nominal)['urdf_path'] == nominal.urdf_path


def test_real_time_runs_ask_for_sched_fifo_polling_idle_cpus_and_a_cpu_each(tmp_path):
    """Real-time runs give bridge and servo SCHED_FIFO 50, polling idle CPUs, a CPU each.

    The bridge takes the second-last allowed CPU, the servo the last. Priority
    0 gives none of it, lock-step never, the recorder never; 100 is refused.
    """
    from takegaki_control.errors import ConfigError
    scenario = Scenario.from_file(FIG6_2)
    bag = str(tmp_path / 'bag')
    realtime = node_parameters(scenario, bag, realtime=True, allowed_cpus={0, 3, 5})
    for node in ('bridge', 'servo'):
        assert realtime[node]['realtime_priority'] == 50
        assert realtime[node]['cpu_dma_latency_us'] == 0
    assert realtime['bridge']['cpu_affinity'] == [3]
    assert realtime['servo']['cpu_affinity'] == [5]
    assert not {'realtime_priority', 'cpu_affinity'} & set(realtime['recorder'])
    assert node_parameters(scenario, bag, realtime=True, realtime_priority=70)['servo'][
        'realtime_priority'] == 70
    for parameters in (node_parameters(scenario, bag, realtime=True, realtime_priority=0),
                       node_parameters(scenario, bag)):
        for values in parameters.values():
            assert not {'realtime_priority', 'cpu_dma_latency_us', 'cpu_affinity'} & set(values)
    with pytest.raises(ConfigError) as caught:
        node_parameters(scenario, bag, realtime=True, realtime_priority=100)
    assert caught.value.field == 'realtime_priority'


def test_a_single_cpu_machine_pins_nothing(tmp_path):
    """With one allowed CPU a real-time run keeps its priority but pins neither node."""
    realtime = node_parameters(Scenario.from_file(FIG6_2), str(tmp_path / 'bag'),
                               realtime=True, allowed_cpus={2})
    for node in ('bridge', 'servo'):
        assert realtime[node]['realtime_priority'] == 50
        assert 'cpu_affinity' not in realtime[node]
    assert realtime_cpu_affinity({7}) == {}
    assert realtime_cpu_affinity({4, 1}) == {'bridge': [1], 'servo': [4]}
