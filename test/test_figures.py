"""Tests of takegaki_control.analysis.figures: what each figure shows, checked on its objects.

Properties, not pixels: the panels a figure has, log axes where the issue
asks for them, a legend on every panel, the tolerance band, the metrics'
settling times, the torque limits, the thesis figure, law and gains in the
title and caption, and the files write_figures and write_run_outputs leave.
"""

import math
import os

import numpy as np
import pytest

from takegaki_control.analysis import compute_metrics, TimeSeries, write_run_outputs
from takegaki_control.analysis.cup_tilt import spill_threshold_rad
from takegaki_control.analysis.experiment_metrics import crank_turn_time, experiment_metrics
from takegaki_control.analysis.figures import (_same_curve, crank_figure, CRANK_RADIUS_M,
                                               cup_tilt, cup_tilt_figure, errors_figure,
                                               FIGURE_FILES, FigureInfo, gains_caption,
                                               gains_figure, law_name, lyapunov_figure,
                                               plot_errors, plot_lyapunov, plot_response,
                                               plot_summary, plot_torques, plot_xy_trace,
                                               response_figure, summary_figure, thesis_figure,
                                               torques_figure, write_figures, xy_trace_figure)
from takegaki_control.analysis.run_outputs import figure_inputs, with_hand_trace
from takegaki_control.runners.scenario import Scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, 'config', 'scenarios')
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
LIMITS = (6.0, 100.0)


def _circle_series(offset=0.0, duration_s=10.0):
    """A hand turning a 0.2 m circle (r, phi) with two joints' torques and H."""
    t = np.linspace(0.0, duration_s, int(50 * duration_s) + 1)
    phi = math.pi + 2.0 * math.pi * np.minimum(t, 10.0) / 10.0
    r = 0.2 + offset * np.sin(t) + 0.005 * np.exp(-2.0 * t)
    centre = np.array([0.6, 0.0, -0.5])
    hand = np.column_stack([centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi),
                            np.full_like(t, centre[2])])
    torque = np.column_stack([5.0 * np.sin(t), 20.0 * np.cos(t)])
    saturated = np.zeros_like(torque, dtype=bool)
    saturated[:5, 0] = True
    y = np.column_stack([r, phi + 0.5 * np.exp(-t)])
    y_ref = np.column_stack([np.full_like(t, 0.2), phi])
    return TimeSeries({'t_s': t, 'y': y, 'y_ref': y_ref, 'hand_position': hand,
                       'torque': torque, 'saturated': saturated,
                       'lyapunov': np.exp(-t), 'kinetic_energy': 0.5 * np.exp(-t),
                       'potential_energy': 0.5 * np.exp(-t)},
                      ('r', 'phi'), ('joint1', 'joint2'), {
                          'scenario': 'fig6_7', 'component_units': {'r': 'm', 'phi': 'rad'},
                          'description': 'Figs. 6-7, 6-8: a circle',
                          'effort_limits_nm': list(LIMITS),
                          'xy_reference': {'centre_world': centre.tolist(), 'radius': 'r',
                                           'angle': 'phi'}})


def _info(series, compare=None):
    metrics = compute_metrics(series)
    if compare is not None:
        metrics['compare'] = compute_metrics(compare)
    return FigureInfo.from_series(series, metrics)


def _is_png(path):
    with open(path, 'rb') as stream:
        data = stream.read()
    return data.startswith(PNG_SIGNATURE) and len(data) > 5000


def _horizontal(axis, value):
    """Lines of ``axis`` that are horizontal at ``value`` (axhline or constant)."""
    found = []
    for line in axis.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        if y.size >= 2 and np.allclose(y, value):
            found.append(line)
    return found


def _vertical(axis, value):
    found = []
    for line in axis.get_lines():
        x = np.asarray(line.get_xdata(), dtype=float)
        if x.size == 2 and np.allclose(x, value):
            found.append(line)
    return found


def _legend_texts(axis):
    return [text.get_text() for text in axis.get_legend().get_texts()]


def test_each_plot_writes_a_png(tmp_path):
    """Every plot_* function writes a PNG file, with and without a comparison run."""
    series, other = _circle_series(), _circle_series(0.01)
    labels = ('adaptive', 'fixed')
    paths = [
        plot_response(series, str(tmp_path / 'response.png'), compare=other, labels=labels),
        plot_errors(series, str(tmp_path / 'errors.png'), compare=other, labels=labels),
        plot_torques(series, str(tmp_path / 'torques.png')),
        plot_xy_trace(series, str(tmp_path / 'xy.png'), compare=other),
        plot_lyapunov(series, str(tmp_path / 'lyapunov.png'), compare=other),
        plot_summary(series, str(tmp_path / 'summary.png'), compare=other),
    ]
    for path in paths:
        assert _is_png(path), path


def test_every_panel_of_every_figure_has_a_legend():
    """Each axes of each figure carries a legend (a comparison run included)."""
    series, other = _circle_series(), _circle_series(0.01)
    info = _info(series, other)
    figures = [response_figure(series, other, info=info), errors_figure(series, other, info=info),
               torques_figure(series, info), xy_trace_figure(series, other, info=info),
               lyapunov_figure(series, other, info=info), summary_figure(series, other, info=info)]
    for figure in figures:
        assert figure.axes
        for axis in figure.axes:
            assert axis.get_legend() is not None, axis.get_title()


def test_errors_are_on_log_axes_with_the_band_and_the_metrics_settling_times():
    """One log axis per unit; the 1 mm band; each settling time of the metrics marked."""
    series = _circle_series()
    metrics = compute_metrics(series)
    info = FigureInfo.from_series(series, metrics)
    figure = errors_figure(series, info=info)
    assert len(figure.axes) == 2  # m (r) and rad (phi)
    for axis, name in zip(figure.axes, ('r', 'phi')):
        assert axis.get_yscale() == 'log'
        assert _horizontal(axis, 1e-3), name  # the default tolerance: 1 mm, 1 mrad
        settling_s = metrics['components'][name]['settling_time_s']
        assert settling_s and settling_s > 0.0
        assert _vertical(axis, series.t_s[0] + settling_s), name
        assert any(f'settles {settling_s:.2f} s' in text for text in _legend_texts(axis))
    assert '1 mm band' in _legend_texts(figure.axes[0])


def test_a_comparison_runs_errors_are_dashed_and_its_settling_times_given():
    """With a comparison: its |e| dashed, its metrics' settling time in the legend."""
    series, other = _circle_series(), _circle_series(0.0005)
    info = _info(series, other)
    axis = errors_figure(series, other, labels=('run', 'slow'), info=info).axes[0]
    dashed = [line for line in axis.get_lines()
              if line.get_linestyle() == '--' and len(line.get_xdata()) == len(other)]
    assert len(dashed) == 1
    other_s = info.compare_settling_time_s['r']
    assert other_s is not None
    assert any(f'slow settles {other_s:.2f} s' in text for text in _legend_texts(axis))


def test_error_band_follows_the_tolerance_and_an_unsettled_component_says_so():
    """A per-component tolerance moves the band; 'not settled' where metrics give None."""
    series = _circle_series()
    metrics = compute_metrics(series, {'r': 2e-3, 'phi': 0.05})
    metrics['components']['r']['settling_time_s'] = None
    info = FigureInfo.from_series(series, metrics, {'r': 2e-3, 'phi': 0.05})
    figure = errors_figure(series, info=info)
    assert _horizontal(figure.axes[0], 2e-3) and not _horizontal(figure.axes[0], 1e-3)
    assert _horizontal(figure.axes[1], 0.05)
    assert 'r: not settled' in _legend_texts(figure.axes[0])


def test_torques_show_their_limits_in_n_m_and_as_fractions():
    """N m panel: a limit in range drawn at ±limit; fraction panel: ±1 and clamped cycles."""
    series = _circle_series()
    figure = torques_figure(series, _info(series))
    newton, fraction = figure.axes
    assert newton.get_ylabel() == 'τ [N m]'
    assert _horizontal(newton, LIMITS[0]) and _horizontal(newton, -LIMITS[0])
    # 100 N m against a 20 N m peak is off scale there: said in the legend, not drawn
    assert not _horizontal(newton, LIMITS[1])
    assert any('off scale' in text for text in _legend_texts(newton))
    assert _horizontal(fraction, 1.0) and _horizontal(fraction, -1.0)
    assert fraction.get_ylim()[0] < -1.0 < 1.0 < fraction.get_ylim()[1]
    peaks = [float(np.max(np.abs(series['torque'][:, j]))) / LIMITS[j] for j in range(2)]
    curves = [line for line in fraction.get_lines() if len(line.get_ydata()) == len(series)]
    assert [float(np.max(np.abs(line.get_ydata()))) for line in curves] == pytest.approx(peaks)
    clamped = [line for line in fraction.get_lines() if line.get_linestyle() == 'None'
               and len(line.get_xdata()) == 5]
    assert len(clamped) == 1
    assert any('clamped' in text for text in _legend_texts(fraction))


def test_lyapunov_is_on_a_log_axis_and_leaves_out_non_positive_values():
    """H(t) on a log axis; H <= 0 samples are not drawn (NaN), the rest are."""
    series = _circle_series()
    columns = {name: series[name] for name in series.columns}
    columns['lyapunov'] = np.where(series.t_s > 5.0, 0.0, series['lyapunov'])
    cut = TimeSeries(columns, series.component_names, series.joint_names, series.metadata)
    info = FigureInfo.from_series(cut, compute_metrics(cut))
    axis = lyapunov_figure(cut, info=info).axes[0]
    assert axis.get_yscale() == 'log'
    h_line = next(line for line in axis.get_lines() if line.get_label().startswith('H'))
    drawn = np.asarray(h_line.get_ydata(), dtype=float)
    assert np.all(np.isnan(drawn[cut.t_s > 5.0]))
    assert np.all(drawn[cut.t_s <= 5.0] > 0.0)
    assert 'largest rise 0 J' in h_line.get_label()


def test_xy_trace_draws_the_reference_circle_the_hand_and_its_ends():
    """The reference lies on the circle about its centre; the hand trace, start and end."""
    series = _circle_series(0.01)
    axis = xy_trace_figure(series).axes[0]
    lines = {line.get_label(): line for line in axis.get_lines()}
    assert {'reference', 'circle centre', 'run', 'start', 'end'} <= set(lines)
    x, y = lines['reference'].get_xdata(), lines['reference'].get_ydata()
    assert np.hypot(x - 0.6, y) == pytest.approx(0.2)
    assert np.allclose(lines['run'].get_xdata(), series['hand_position'][:, 0])


def test_summary_has_the_moving_responses_every_error_torques_h_and_the_trace():
    """Summary: the moving phi (r is held), errors per unit (log), torques, H (log), X-Y."""
    series = _circle_series()
    figure = summary_figure(series, info=_info(series))
    titles = [axis.get_title() for axis in figure.axes]
    assert len(figure.axes) == 1 + 2 + 3
    assert 'r held' in titles[0]
    assert figure.axes[0].get_ylabel() == 'phi [rad]'
    assert [axis.get_yscale() for axis in figure.axes[1:3]] == ['log', 'log']
    torques, lyapunov, xy = figure.axes[3:]
    assert torques.get_ylabel() == 'τ [N m]' and _horizontal(torques, LIMITS[0])
    assert lyapunov.get_yscale() == 'log'
    assert xy.get_xlabel() == 'X [m]'


def test_titles_name_the_thesis_figure_the_law_and_the_caption_the_gains():
    """fig6_5: 'Fig. 6-5', '(3-19)' in every title; the caption line gives W, Q2, Q1, period."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_5.yaml'))
    series = _circle_series()
    info = FigureInfo.from_scenario(scenario)
    assert info.thesis_figure == 'Fig. 6-5'
    assert info.law.startswith('(3-19) task-space regulation, Cartesian (x, y, z, theta4)')
    assert info.caption == ('Gains: W = diag(30, 30, 30, 5), Q2 = diag(15, 20, 15, 5), '
                            'Q1 = 0; servo period 1 ms')
    assert info.effort_limits_nm == (200.0,) * 4
    for figure in (errors_figure(series, info=info), summary_figure(series, info=info)):
        title = figure._suptitle.get_text()
        assert 'Fig. 6-5' in title and '(3-19)' in title
        assert any(text.get_text() == info.caption for text in figure.texts)


@pytest.mark.parametrize('name, law, compare_law', [
    ('fig6_2', '(3-36) PD with gravity bias', None),
    ('fig6_7', '(4-3) tracking, cylindrical (r, phi, z, theta4)', '(4-3) tracking + (4-15)'),
    ('fig6_10', '(5-4) adaptive, (5-11) adapting K1, K2, K3, k',
     '(5-4) with fixed gains (no adaptation)'),
    ('fig6_13', '(5-4) adaptive, (5-11) adapting K3, k', '(5-4) with fixed gains'),
])
def test_the_law_is_named_by_its_thesis_equations(name, law, compare_law):
    """law_name gives the thesis's equation numbers of the scenario's and comparison's laws."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, f'{name}.yaml'))
    assert law_name(scenario).startswith(law)
    compared = scenario.compared()
    info = FigureInfo.from_scenario(scenario, compared=compared)
    if compare_law is None:
        assert compared is None and info.compare_law == ''
    else:
        assert info.compare_law.startswith(compare_law)
        assert f'Compare "{scenario.compare_label}"' in info.caption


def test_adaptive_gains_caption_and_the_amplifier_limit():
    """Adaptive caption shows K(0), the rate products and Lambda; a lower amplifier limit wins."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_10.yaml'))
    caption = gains_caption(scenario.servo)
    for part in ('K1(0) = diag(15, 15, 15, 4)', 'K3(0) = -1 I', 'k(0) = 0',
                 'γα = (300, 300, 200, 10)', 'Λ2 = 125 I', 'Q1 = 0'):
        assert part in caption
    limited = scenario.variant({'devices': {'amplifier': {
        'torque_constant_nm_per_a': 2.0, 'current_limit_a': [10.0, 200.0, 10.0, 10.0]}}})
    info = FigureInfo.from_scenario(limited)
    assert info.effort_limits_nm == (20.0, 200.0, 20.0, 20.0)
    assert 'amplifier' in info.limit_source
    assert 'amplifier' not in FigureInfo.from_scenario(scenario).limit_source  # no amplifier
    emulated = FigureInfo.from_scenario(Scenario.from_file(os.path.join(SCENARIOS,
                                                                        'fig7_2.yaml')))
    assert emulated.effort_limits_nm == (60.0, 60.0, 20.0, 20.0, 5.0, 5.0)  # K_t i_max = URDF
    assert emulated.limit_source == 'effort / amplifier limits'


def test_thesis_figure_comes_from_the_description_or_the_name():
    """'Figs. 6-7, 6-8' from the description; 'Fig. 6-5' from fig6_5; '' otherwise."""
    assert thesis_figure('fig6_7', 'Figs. 6-7, 6-8: (4-3) in cylindrical') == 'Figs. 6-7, 6-8'
    assert thesis_figure('fig6_5_fast', 'a faster variant') == 'Fig. 6-5'
    assert thesis_figure('mine', 'no figure') == ''


def test_a_comparison_with_its_own_reference_gets_it_drawn():
    """A comparison reference is drawn only where it differs from the run's (longer tails too)."""
    series = _circle_series()
    t = series.t_s
    phi = series['y_ref'][:, 1]
    assert _same_curve(t, phi, t, phi.copy())
    assert not _same_curve(t, phi, t, phi + 1e-3)
    assert not _same_curve(t, phi, t[:-1], phi[:-1])  # the longer one moves on
    held = np.full_like(t, 0.2)
    assert _same_curve(t, held, t[:-10], held[:-10])  # the longer one holds its value
    longer = _circle_series(duration_s=11.0)
    axes = response_figure(series, compare=longer).axes
    labels = [[line.get_label() for line in axis.get_lines()] for axis in axes]
    assert 'reference (compare)' not in labels[0]  # r: held at 0.2 m in both
    shift = np.array([0.0, 0.1])
    late = TimeSeries({'t_s': t, 'y': series['y'] - shift, 'y_ref': series['y_ref'] - shift},
                      ('r', 'phi'), (), {})
    axes = response_figure(series, compare=late).axes
    assert 'reference (compare)' in [line.get_label() for line in axes[1].get_lines()]


def test_write_figures_picks_what_the_series_supports(tmp_path):
    """Summary, response, errors always; torques, X-Y trace and H only with their columns."""
    full = write_figures(_circle_series(), str(tmp_path / 'full'))
    assert [os.path.basename(p) for p in full] == list(FIGURE_FILES[:6])
    series = _circle_series()
    bare = TimeSeries({'t_s': series.t_s, 'y': series['y'], 'y_ref': series['y_ref']},
                      series.component_names)
    paths = write_figures(bare, str(tmp_path / 'bare'))
    assert [os.path.basename(p) for p in paths] == ['summary.png', 'response.png',
                                                    'errors.png']
    assert all(_is_png(p) for p in full + paths)


def _scenario_series(scenario, count=200):
    """A made-up run of ``scenario``: joints moving linearly, y = the task of q."""
    from takegaki_control.task import TaskSpace
    model = scenario.model
    servo = scenario.servo
    task = TaskSpace.from_spec(model, servo.system, servo.cylinder_centre)
    q0 = scenario.initial_positions
    q = q0 + np.linspace(0.0, 1.0, count)[:, None] * 0.2
    y = np.array([task.evaluate(model.kinematics(row))[0] for row in q])
    y_ref = np.repeat(y[-1:] + 0.01, count, axis=0)
    return TimeSeries({'t_s': np.arange(count) * 0.01, 'q': q, 'y': y, 'y_ref': y_ref,
                       'torque': np.zeros((count, model.dof)),
                       'lyapunov': np.exp(-np.arange(count) * 0.01)},
                      task.names, model.joint_names, {'scenario': scenario.name})


@pytest.mark.parametrize('name', ['fig6_5', 'fig6_2'])
def test_every_run_gets_a_hand_trace_and_its_reference(name):
    """with_hand_trace: hand from q; reference = Cartesian (x, y) or the joint target's hand."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, f'{name}.yaml'))
    series = _scenario_series(scenario)
    traced = with_hand_trace(series, scenario)
    model = scenario.model
    expected = np.array([model.kinematics(q).hand_position for q in series['q']])
    assert np.allclose(traced['hand_position'], expected)
    reference = traced['hand_reference']
    if name == 'fig6_5':
        names = series.component_names
        assert np.allclose(reference[:, 0], series['y_ref'][:, names.index('x')])
        assert np.allclose(reference[:, 1], series['y_ref'][:, names.index('y')])
    else:
        from takegaki_control.law.servo_config import joint_space_map
        from takegaki_control.task import TaskSpace
        servo = scenario.servo
        matrix = joint_space_map(TaskSpace.from_spec(model, servo.system))
        q_ref = np.linalg.solve(matrix, series['y_ref'][-1])
        assert np.allclose(reference[-1], model.kinematics(q_ref).hand_position)
    assert 'hand_reference' not in series and 'hand_position' not in series


def test_run_outputs_of_a_cartesian_run_include_every_figure(tmp_path):
    """write_run_outputs with a scenario: all six PNGs, the X-Y trace too; series unchanged."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_5.yaml'))
    series = _scenario_series(scenario)
    metrics = write_run_outputs(series, str(tmp_path), scenario)
    assert metrics['figures'] == list(FIGURE_FILES[:6])  # no crank, adaptation or cup
    assert all(_is_png(str(tmp_path / name)) for name in metrics['figures'])
    assert 'hand_position' not in TimeSeries.load(str(tmp_path / 'series.npz'))


def test_run_outputs_of_a_crank_run_draw_the_crank_and_its_circle(tmp_path):
    """write_run_outputs with fig7_6: crank.png too; the X-Y trace's circle from the scenario."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig7_6.yaml'))
    info = FigureInfo.from_scenario(scenario)
    series = _crank_series()
    columns = {name: series[name] for name in series.columns}
    centre = np.asarray(info.crank_centre_world)
    columns['hand_position'] = columns['hand_position'] - CRANK_CENTRE + centre
    count = len(series)
    y = np.zeros((count, len(scenario.component_names)))
    y[:, 0] = series['crank_angle']
    columns.update(y=y, y_ref=y + 0.01, torque=np.zeros((count, 6)))
    run = TimeSeries(columns, scenario.component_names, scenario.model.joint_names,
                     {'scenario': 'fig7_6'})
    metrics = write_run_outputs(run, str(tmp_path), scenario)
    assert 'crank.png' in metrics['figures'] and 'xy_trace.png' in metrics['figures']
    assert 'gains.png' not in metrics['figures']
    drawn, _, _, drawn_info = figure_inputs(run, metrics, scenario)
    circle, = _labelled(xy_trace_figure(drawn, info=drawn_info).axes[0], 'crank circle')
    assert np.hypot(circle.get_xdata() - centre[0], circle.get_ydata() - centre[1]) == (
        pytest.approx(0.175))


def test_a_state_lost_in_the_bag_leaves_a_gap_in_the_hand_trace_not_no_trace(tmp_path):
    """Rows without q (a bag's lost states) get NaN hand positions; the X-Y trace is drawn."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_5.yaml'))
    series = _scenario_series(scenario)
    columns = {name: series[name].copy() for name in series.columns}
    columns['q'][50:60] = np.nan
    gappy = TimeSeries(columns, series.component_names, series.joint_names, series.metadata)
    traced = with_hand_trace(gappy, scenario)
    hand = traced['hand_position']
    assert np.all(np.isnan(hand[50:60]))
    assert np.all(np.isfinite(np.delete(hand, range(50, 60), axis=0)))
    metrics = write_run_outputs(gappy, str(tmp_path), scenario)
    assert 'xy_trace.png' in metrics['figures']
    axis = xy_trace_figure(traced).axes[0]
    end = next(line for line in axis.get_lines() if line.get_label() == 'end')
    assert np.allclose([end.get_xdata()[0], end.get_ydata()[0]], hand[-1, :2])


# --- the 6-DOF experiments of §7.4 ----------------------------------------------------

CRANK_CENTRE = (0.36, 0.02, -0.54)


def _with(series, columns=None, metadata=None):
    """``series`` with extra columns and metadata."""
    merged = {name: series[name] for name in series.columns}
    merged.update(columns or {})
    return TimeSeries(merged, series.component_names, series.joint_names,
                      dict(series.metadata, **(metadata or {})))


def _crank_series(radius_m=0.175, duration_s=12.0):
    """A hand turning a crank of ``radius_m`` about CRANK_CENTRE, unevenly, a turn in ~10 s."""
    t = np.linspace(0.0, duration_s, int(20 * duration_s) + 1)
    angle = 2.0 * math.pi * t / 10.0 + 0.3 * np.sin(t)
    rate = 2.0 * math.pi / 10.0 + 0.3 * np.cos(t)
    centre = np.array(CRANK_CENTRE)
    hand = np.column_stack([centre[0] + radius_m * np.cos(angle),
                            centre[1] + radius_m * np.sin(angle), np.full_like(t, centre[2])])
    force = np.column_stack([3.0 + np.sin(t), np.zeros_like(t), 4.0 * np.ones_like(t)])
    y = np.column_stack([angle, hand[:, 2]])
    y_ref = np.column_stack([angle + 0.35, np.full_like(t, centre[2])])
    return TimeSeries({'t_s': t, 'y': y, 'y_ref': y_ref, 'hand_position': hand,
                       'torque': np.zeros((t.size, 2)), 'lyapunov': np.exp(-t),
                       'crank_angle': angle, 'crank_rate_rad_s': rate, 'handle_force_n': force},
                      ('crank', 'z'), ('joint1', 'joint2'), {
                          'scenario': 'fig7_6', 'component_units': {'crank': 'rad', 'z': 'm'},
                          'crank': {'centre_world': list(CRANK_CENTRE), 'radius_m': radius_m}})


def _adaptive_series(cutoff_s=None):
    """Two joints with K1 constant, K3 and k adapting."""
    series = _circle_series(duration_s=2.0)
    count = len(series)
    ramp = np.linspace(0.0, 1.0, count)
    eye = np.eye(2)[None, :, :]
    k3 = eye * np.column_stack([0.1 * ramp, -0.2 * ramp])[:, :, None]
    columns = {'K1': np.repeat(2.0 * eye, count, axis=0), 'K2': np.repeat(3.0 * eye, count, 0),
               'K3': k3, 'k': np.column_stack([ramp, 0.5 * ramp ** 2])}
    return _with(series, columns, {'k3_cutoff_s': cutoff_s} if cutoff_s else None)


def _labelled(axis, prefix):
    return [line for line in axis.get_lines() if str(line.get_label()).startswith(prefix)]


def test_crank_radius_default_is_the_bridges():
    """A crank without radius_m is drawn with the bridge's default radius (thesis: 0.175 m)."""
    from sim_bridge.crank import THESIS_RADIUS_M
    assert CRANK_RADIUS_M == THESIS_RADIUS_M


@pytest.mark.parametrize('radius_m', [0.175, 0.25])
def test_xy_trace_draws_the_crank_circle_from_the_scenario(radius_m):
    """fig7_6: the crank circle has the scenario's radius, about the centre the bridge uses.

    Without centre_world the bridge puts the handle at the hand at the initial
    positions, the centre radius_m back along initial_angle_rad (0: -x).
    """
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig7_6.yaml'))
    if radius_m != 0.175:
        scenario = scenario.variant({'crank': {'radius_m': radius_m}})
    info = FigureInfo.from_scenario(scenario)
    hand = scenario.model.kinematics(np.asarray(scenario.initial_positions)).hand_position
    assert info.crank_radius_m == radius_m
    assert np.allclose(info.crank_centre_world, hand - [radius_m, 0.0, 0.0])
    axis = xy_trace_figure(_crank_series(radius_m), info=info).axes[0]
    circle, = _labelled(axis, 'crank circle')
    assert f'r = {radius_m * 1e3:.0f} mm' in circle.get_label()
    x, y = circle.get_xdata(), circle.get_ydata()
    assert np.hypot(x - info.crank_centre_world[0], y - info.crank_centre_world[1]) == (
        pytest.approx(radius_m))
    centre, = _labelled(axis, 'crank centre')
    assert np.allclose([centre.get_xdata()[0], centre.get_ydata()[0]],
                       info.crank_centre_world[:2])


def test_no_crank_circle_without_a_crank():
    """fig6_5 has no crank: no crank circle on its X-Y trace, no crank figure."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig6_5.yaml'))
    info = FigureInfo.from_scenario(scenario)
    assert info.crank_centre_world is None and info.crank_radius_m is None
    axis = xy_trace_figure(_circle_series(), info=info).axes[0]
    assert not _labelled(axis, 'crank')


def test_crank_figure_shows_hand_xy_angle_turn_rate_and_force():
    """crank.png: hand X, Y (Fig. 7-6(a)); angle, 2 pi, turn time; rate mean and CV; |F| max."""
    series = _crank_series()
    figure = crank_figure(series)
    hand, angle, rate, force = figure.axes
    x_line, = _labelled(hand, 'hand X')
    assert np.allclose(x_line.get_ydata(), series['hand_position'][:, 0])
    assert _horizontal(angle, 2.0 * math.pi)
    turn_s = crank_turn_time(series.t_s, series['crank_angle'])
    assert turn_s == pytest.approx(10.0, abs=0.6)
    assert _vertical(angle, turn_s)
    reference, = _labelled(angle, 'reference')
    assert np.allclose(reference.get_ydata(), series['y_ref'][:, 0] - series['crank_angle'][0])
    metrics = experiment_metrics(series)
    mean_line = _horizontal(rate, metrics['crank_rate_mean_rad_s'])
    assert mean_line and f'CV {metrics["crank_rate_cv"]:.2f}' in mean_line[0].get_label()
    magnitude = np.linalg.norm(series['handle_force_n'], axis=1)
    force_line, = _labelled(force, '|F|')
    assert np.allclose(force_line.get_ydata(), magnitude)
    assert f'max {magnitude.max():.3g} N' in force_line.get_label()


def test_a_crank_replayed_from_a_bag_gets_its_figure_without_rate_or_force():
    """A bag gives the crank reading only, with a lost sample: rate differenced, no force panel."""
    series = _crank_series()
    columns = {name: series[name].copy() for name in series.columns
               if name not in ('crank_rate_rad_s', 'handle_force_n')}
    columns['crank_angle'][40] = np.nan
    replayed = TimeSeries(columns, series.component_names, series.joint_names, series.metadata)
    figure = crank_figure(replayed)
    assert len(figure.axes) == 3  # hand X, Y; angle; rate
    rate, = _labelled(figure.axes[2], 'rate (differenced reading)')
    assert np.isfinite(rate.get_ydata()[:38]).all()
    assert not _labelled(figure.axes[1], 'turned in')  # no turn time across a lost sample
    assert 'grip force' not in figure._suptitle.get_text()
    assert 'grip force' in crank_figure(series)._suptitle.get_text()


def test_crank_and_gain_and_cup_figures_appear_only_with_their_data(tmp_path):
    """write_figures: crank.png with crank_angle, gains.png with K*, cup_tilt.png with a tilt."""
    def written(series, name, info=None):
        return [os.path.basename(p) for p in write_figures(series, str(tmp_path / name),
                                                           info=info)]

    plain = written(_circle_series(), 'plain')
    assert not {'crank.png', 'gains.png', 'cup_tilt.png'} & set(plain)
    crank = written(_crank_series(), 'crank')
    assert 'crank.png' in crank and 'gains.png' not in crank
    adaptive = written(_adaptive_series(), 'gains')
    assert 'gains.png' in adaptive and 'cup_tilt.png' not in adaptive
    cupped = _with(_circle_series(), {'cup_tilt_rad': np.full(501, 0.1)},
                   {'cup': {'radius_m': 0.03, 'height_m': 0.1, 'fill_m': 0.07}})
    cup = written(cupped, 'cup')
    assert 'cup_tilt.png' in cup
    assert all(_is_png(str(tmp_path / 'cup' / name)) for name in cup)


def test_gains_figure_draws_what_adapts_and_the_k3_cut_off():
    """gains.png: K3 and k (K1, K2 constant: left out), their diagonals; the T/2 cut-off line."""
    series = _adaptive_series(cutoff_s=0.8)
    info = FigureInfo.from_series(series)
    assert info.k3_cutoff_s == 0.8
    figure = gains_figure(series, info=info)
    k3, k = figure.axes
    assert k3.get_ylabel() == 'diag K3' and k.get_ylabel() == 'k'
    curves = [line for line in k3.get_lines() if len(line.get_xdata()) == len(series)]
    assert np.allclose(curves[1].get_ydata(), series['K3'][:, 1, 1])
    assert _vertical(k3, 0.8) and not _vertical(k, 0.8)
    other = _adaptive_series()
    k3_compared = gains_figure(series, compare=other, labels=('run', 'ideal'), info=info).axes[0]
    dashed = [line for line in k3_compared.get_lines() if line.get_linestyle() == '--'
              and len(line.get_xdata()) == len(other)]
    assert len(dashed) == 2 and 'dashed: ideal' in _legend_texts(k3_compared)
    constant = _adaptive_series()
    columns = {name: constant[name] for name in constant.columns if name not in ('K3', 'k')}
    fixed = TimeSeries(columns, constant.component_names, constant.joint_names)
    assert [axis.get_ylabel() for axis in gains_figure(fixed).axes] == [
        'diag K1 (constant)', 'diag K2 (constant)']


@pytest.mark.parametrize('name, cutoff_s', [('fig7_8', 0.8), ('fig7_7', None),
                                            ('fig6_10', None)])
def test_the_k3_cut_off_is_t_over_2_of_the_scenarios_reference(name, cutoff_s):
    """fig7_8 cuts K3 off after T/2 = 0.8 s; fig7_7 and fig6_10 do not."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, f'{name}.yaml'))
    assert FigureInfo.from_scenario(scenario).k3_cutoff_s == cutoff_s


def test_cup_tilt_figure_draws_the_tilt_against_the_spill_threshold():
    """cup_tilt.png: the tilt in degrees, the threshold atan((H - h) / R), cycles above marked."""
    series = _circle_series()
    tilt = 0.8 * np.sin(series.t_s) ** 2  # above the 0.588 rad threshold at times
    cupped = _with(series, {'cup_tilt_rad': tilt},
                   {'cup': {'radius_m': 0.03, 'height_m': 0.1, 'fill_m': 0.08}})
    info = FigureInfo.from_series(cupped)
    threshold = spill_threshold_rad(0.03, 0.1, 0.08)
    assert info.cup_spill_threshold_rad == pytest.approx(threshold)
    axis = cup_tilt_figure(cupped, info=info).axes[0]
    line, = _labelled(axis, 'liquid tilt')
    assert np.allclose(line.get_ydata(), np.degrees(tilt))
    limit, = _labelled(axis, 'spill threshold')
    assert np.allclose(limit.get_ydata(), math.degrees(threshold))
    above, = _labelled(axis, 'above')
    assert len(above.get_xdata()) == int(np.sum(tilt > threshold))


def test_cup_tilt_comes_from_the_series_column_only():
    """The figure draws the cup_tilt_rad column the runner and the replay add; none without it."""
    t = np.linspace(0.0, 1.0, 11)
    series = TimeSeries({'t_s': t, 'y': t[:, None], 'y_ref': t[:, None]}, ('x',))
    assert cup_tilt(series) is None
    cupped = TimeSeries({'t_s': t, 'y': t[:, None], 'y_ref': t[:, None],
                         'cup_tilt_rad': 0.1 * t}, ('x',))
    assert np.allclose(cup_tilt(cupped), 0.1 * t)


def test_summary_gets_an_experiment_row_with_the_crank_or_the_gains():
    """Summary: crank angle, rate and grip force panels with a crank; K3 and k when adapting."""
    titles = [axis.get_title() for axis in summary_figure(_crank_series()).axes]
    assert {'crank angle and one turn', 'crank rate', 'grip force on the handle'} <= set(titles)
    titles = [axis.get_title() for axis in summary_figure(_adaptive_series()).axes]
    assert {'adaptive K3', 'adaptive k'} <= set(titles)
    titles = [axis.get_title() for axis in summary_figure(_circle_series()).axes]
    assert not [title for title in titles if 'crank' in title or 'adaptive' in title]


def test_a_cup_scenario_draws_its_tilt_against_its_spill_threshold(tmp_path):
    """fig7_3's analysis.cup sets the threshold; a run with cup_tilt_rad gets cup_tilt.png."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, 'fig7_3.yaml'))
    cup = scenario.analysis['cup']
    info = FigureInfo.from_scenario(scenario)
    assert info.cup_spill_threshold_rad == pytest.approx(
        spill_threshold_rad(cup['radius_m'], cup['height_m'], cup['fill_m']))
    count = 50
    q = np.repeat(np.asarray(scenario.initial_positions, dtype=float)[None], count, axis=0)
    names = scenario.component_names
    columns = {'t_s': np.arange(count) * 0.05, 'q': q, 'y': np.zeros((count, len(names))),
               'y_ref': np.zeros((count, len(names))),
               'cup_tilt_rad': np.linspace(0.0, 0.2, count)}
    series = TimeSeries(columns, names, scenario.model.joint_names, {'scenario': 'fig7_3'})
    metrics = write_run_outputs(series, str(tmp_path), scenario)
    assert 'cup_tilt.png' in metrics['figures']
    del columns['cup_tilt_rad']
    bare = TimeSeries(columns, names, scenario.model.joint_names, {'scenario': 'fig7_3'})
    bare_metrics = write_run_outputs(bare, str(tmp_path / 'bare'), scenario)
    assert 'cup_tilt.png' not in bare_metrics['figures']
