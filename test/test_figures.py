"""Tests of takegaki_control.analysis.figures: PNGs of responses, X-Y traces, Lyapunov."""

import math

import numpy as np

from takegaki_control.analysis import (plot_lyapunov, plot_response, plot_xy_trace, TimeSeries,
                                       write_figures)
from takegaki_control.analysis.figures import _same_curve

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def _circle_series(offset=0.0):
    t = np.linspace(0.0, 10.0, 501)
    phi = math.pi + 2.0 * math.pi * t / 10.0
    r = 0.2 + offset * np.sin(t)
    centre = np.array([0.6, 0.0, -0.5])
    hand = np.column_stack([centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi),
                            np.full_like(t, centre[2])])
    y = np.column_stack([r, phi])
    y_ref = np.column_stack([np.full_like(t, 0.2), phi])
    return TimeSeries({'t_s': t, 'y': y, 'y_ref': y_ref, 'hand_position': hand,
                       'lyapunov': np.exp(-t), 'kinetic_energy': 0.5 * np.exp(-t),
                       'potential_energy': 0.5 * np.exp(-t)},
                      ('r', 'phi'), (), {
                          'scenario': 'circle', 'component_units': {'r': 'm', 'phi': 'rad'},
                          'xy_reference': {'centre_world': centre.tolist(), 'radius': 'r',
                                           'angle': 'phi'}})


def _is_png(path):
    with open(path, 'rb') as stream:
        data = stream.read()
    return data.startswith(PNG_SIGNATURE) and len(data) > 5000


def test_each_plot_writes_a_png(tmp_path):
    """Response (with a comparison), X-Y trace and Lyapunov plots are PNG files."""
    series, other = _circle_series(), _circle_series(0.01)
    paths = [
        plot_response(series, str(tmp_path / 'response.png'), compare=other,
                      labels=('adaptive', 'fixed')),
        plot_xy_trace(series, str(tmp_path / 'xy.png'), compare=other),
        plot_lyapunov(series, str(tmp_path / 'lyapunov.png')),
    ]
    for path in paths:
        assert _is_png(path), path


def test_a_comparison_with_its_own_reference_gets_it_drawn(tmp_path):
    """A comparison whose reference differs (e.g. a smooth start) is drawn against its own."""
    series = _circle_series()
    t = series.t_s
    assert _same_curve(t, series['y_ref'][:, 1], t, series['y_ref'][:, 1].copy())
    assert not _same_curve(t, series['y_ref'][:, 1], t, series['y_ref'][:, 1] + 1e-3)
    assert not _same_curve(t, series['y_ref'][:, 1], t[:-1], series['y_ref'][:-1, 1])
    shift = np.array([0.0, 0.1])
    late = TimeSeries({'t_s': t, 'y': series['y'] - shift, 'y_ref': series['y_ref'] - shift},
                      ('r', 'phi'), (), {})
    assert _is_png(plot_response(series, str(tmp_path / 'response.png'), compare=late))


def test_write_figures_picks_what_the_series_supports(tmp_path):
    """write_figures draws the X-Y trace only with hand positions, H only with H."""
    full = write_figures(_circle_series(), str(tmp_path / 'full'))
    assert [p.rsplit('/', 1)[1] for p in full] == ['response.png', 'xy_trace.png',
                                                   'lyapunov.png']
    series = _circle_series()
    bare = TimeSeries({'t_s': series.t_s, 'y': series['y'], 'y_ref': series['y_ref']},
                      series.component_names)
    paths = write_figures(bare, str(tmp_path / 'bare'))
    assert [p.rsplit('/', 1)[1] for p in paths] == ['response.png']
    assert all(_is_png(p) for p in full + paths)
