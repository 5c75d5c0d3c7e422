"""PNG figures of a run in the thesis's style (Figs. 6-2 … 6-13).

- :func:`plot_response`: each task component against its reference over
  time, one panel per component (reference dashed; with a comparison run,
  as in Figs. 6-10 … 6-13, the comparison thick and this run thin).
- :func:`plot_xy_trace`: the hand's trace in the X-Y plane (Fig. 6-7), with
  the reference circle where the series knows its centre.
- :func:`plot_lyapunov`: H(t) and its kinetic and spring parts.

Only matplotlib's object API with the Agg canvas is used: no pyplot state,
no display needed.
"""

import os

import numpy as np


def _figure(width_in, height_in):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def _label(series, name):
    unit = series.metadata.get('component_units', {}).get(name, '')
    return f'{name} [{unit}]' if unit else name


def _title(series, text):
    name = series.metadata.get('scenario', '')
    return f'{name}: {text}' if name else text


def _save(figure, axis, series, title, path):
    """Legend and title on ``axis``, then lay the figure out and write it to ``path``."""
    axis.legend(loc='best', fontsize='small')
    axis.set_title(_title(series, title))
    figure.tight_layout()
    figure.savefig(path)
    return path


def _same_curve(t_a, a, t_b, b):
    """Whether two sampled curves coincide (same times, values within rounding)."""
    return (t_a.shape == t_b.shape and np.allclose(t_a, t_b)
            and np.allclose(a, b, rtol=1e-9, atol=1e-12))


def plot_response(series, path, compare=None, labels=('run', 'compare')):
    """Each task component and its reference over time.

    Args:
        series: ``TimeSeries`` with ``y`` and ``y_ref``.
        path: PNG file to write.
        compare: Optional second ``TimeSeries`` (same components) drawn thick,
            with its own reference dotted where that differs from this run's.
        labels: Legend names of ``series`` and ``compare``.

    Returns:
        str: ``path``.
    """
    names = series.component_names
    figure = _figure(7.0, 1.9 * len(names) + 0.8)
    axes = figure.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    t_s = series.t_s
    # y drawn as y_ref + error, so a periodic component (phi) follows its unwrapped reference.
    response = series['y_ref'] + series.task_error()
    for i, (name, axis) in enumerate(zip(names, axes)):
        axis.plot(t_s, series['y_ref'][:, i], 'k--', linewidth=1.0, label='reference')
        if compare is not None:
            j = compare.component_index(name)
            compare_reference = compare['y_ref'][:, j]
            if not _same_curve(compare.t_s, compare_reference, t_s, series['y_ref'][:, i]):
                axis.plot(compare.t_s, compare_reference, ':', color='0.35', linewidth=1.0,
                          label=f'reference ({labels[1]})')
            axis.plot(compare.t_s, compare_reference + compare.task_error()[:, j],
                      color='0.35', linewidth=2.6, label=labels[1])
        axis.plot(t_s, response[:, i], color='C0', linewidth=1.1, label=labels[0])
        axis.set_ylabel(_label(series, name))
        axis.grid(True, linewidth=0.3)
    axes[-1].set_xlabel('t [s]')
    return _save(figure, axes[0], series, 'response', path)


def plot_xy_trace(series, path, compare=None, labels=('run', 'compare')):
    """The hand's trace in the X-Y plane (needs the ``hand_position`` column).

    With ``metadata['xy_reference']`` = ``{centre_world, radius, angle}`` the
    reference (r, phi) is drawn as a dashed trace about that centre.

    Returns:
        str: ``path``.
    """
    figure = _figure(5.5, 5.5)
    axis = figure.subplots()
    reference = series.metadata.get('xy_reference')
    if reference is not None:
        centre = np.asarray(reference['centre_world'], dtype=float)
        radius = series['y_ref'][:, series.component_index(reference['radius'])]
        angle = series['y_ref'][:, series.component_index(reference['angle'])]
        axis.plot(centre[0] + radius * np.cos(angle), centre[1] + radius * np.sin(angle), 'k--',
                  linewidth=1.0, label='reference')
        axis.plot([centre[0]], [centre[1]], 'k+')
    if compare is not None and 'hand_position' in compare:
        hand = compare['hand_position']
        axis.plot(hand[:, 0], hand[:, 1], color='0.35', linewidth=2.6, label=labels[1])
    hand = series['hand_position']
    axis.plot(hand[:, 0], hand[:, 1], color='C0', linewidth=1.1, label=labels[0])
    axis.plot([hand[0, 0]], [hand[0, 1]], 'o', color='C0', markersize=4)
    axis.set_aspect('equal', adjustable='datalim')
    axis.set_xlabel('X [m]')
    axis.set_ylabel('Y [m]')
    axis.grid(True, linewidth=0.3)
    return _save(figure, axis, series, 'hand trace in the X-Y plane', path)


def plot_lyapunov(series, path):
    """H(t) with its kinetic and spring parts (needs the ``lyapunov`` column).

    Returns:
        str: ``path``.
    """
    figure = _figure(7.0, 3.2)
    axis = figure.subplots()
    t_s = series.t_s
    axis.plot(t_s, series['lyapunov'], color='C0', linewidth=1.4, label='H')
    for name, style, label in (('kinetic_energy', 'C1', r'kinetic $\dot{x}^T R \dot{x}/2$'),
                               ('potential_energy', 'C2', r'spring $e^T W e/2$')):
        if name in series:
            axis.plot(t_s, series[name], color=style, linewidth=0.8, label=label)
    axis.set_xlabel('t [s]')
    axis.set_ylabel('J')
    axis.grid(True, linewidth=0.3)
    return _save(figure, axis, series, 'Lyapunov function', path)


def write_figures(series, out_dir, compare=None, labels=('run', 'compare')):
    """Write every figure the series supports into ``out_dir``.

    Returns:
        list of str: Paths written (``response.png``, ``xy_trace.png`` if the
        series has hand positions, ``lyapunov.png`` if it has H).
    """
    os.makedirs(out_dir, exist_ok=True)
    paths = [plot_response(series, os.path.join(out_dir, 'response.png'), compare, labels)]
    if 'hand_position' in series and np.all(np.isfinite(series['hand_position'])):
        paths.append(plot_xy_trace(series, os.path.join(out_dir, 'xy_trace.png'), compare,
                                   labels))
    if 'lyapunov' in series and np.any(np.isfinite(series['lyapunov'])):
        paths.append(plot_lyapunov(series, os.path.join(out_dir, 'lyapunov.png')))
    return paths
