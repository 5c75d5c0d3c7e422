"""Figures of the sweep analyses: heat maps with the certificates drawn over, distributions.

Object API on the Agg canvas (no pyplot state), one PNG each, written beside
the table. Cells are the grid's points (a sweep's axes are rectangular).
"""

import numpy as np


def _figure(width_in, height_in):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), dpi=110)
    FigureCanvasAgg(figure)
    return figure


def _grid(x, y, values):
    """(unique x, unique y, matrix [len(y), len(x)]) of values on a rectangular grid."""
    xs, ys = np.unique(x), np.unique(y)
    matrix = np.full((len(ys), len(xs)), np.nan)
    matrix[np.searchsorted(ys, y), np.searchsorted(xs, x)] = values
    return xs, ys, matrix


def _geometric(centres):
    """Whether positive centres spanning a factor of 8 or more are better drawn on a log axis."""
    return len(centres) > 1 and centres[0] > 0.0 and centres[-1] / centres[0] >= 8.0


def _edges(centres):
    """Cell edges around sorted centres (geometric midpoints for a log axis)."""
    if len(centres) == 1:
        return np.array([centres[0] * 0.9, centres[0] * 1.1]) if centres[0] else np.array(
            [-0.5, 0.5])
    if _geometric(centres):
        return np.exp(_edges(np.log(centres)))
    middle = 0.5 * (centres[1:] + centres[:-1])
    return np.concatenate([[2 * centres[0] - middle[0]], middle,
                           [2 * centres[-1] - middle[-1]]])


def region_figure(path, x, y, converged, certified, v0_on_plane, mu, target, half, names,
                  title):
    """Converged starts as a map, the 3.5 region {V0 < mu} and the box A over it.

    Args:
        path: PNG path.
        x, y: Start values of the two components per point.
        converged, certified: Per point booleans.
        v0_on_plane: V0 on a grid of the plane (callable of two arrays), J.
        mu: The guaranteed mu, J.
        target, half: Target and half-widths of A in the plane's two components.
        names: Axis labels.
        title: Figure title.

    Returns:
        str: ``path``.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch, Rectangle

    figure = _figure(6.4, 5.6)
    axes = figure.add_subplot(1, 1, 1)
    xs, ys, matrix = _grid(x, y, converged.astype(float))
    axes.pcolormesh(_edges(xs), _edges(ys), matrix, shading='flat',
                    cmap=ListedColormap(['#f4b6b6', '#b8e0b0']), vmin=0.0, vmax=1.0)
    fine_x = np.linspace(target[0] - half[0], target[0] + half[0], 241)
    fine_y = np.linspace(target[1] - half[1], target[1] + half[1], 241)
    grid_x, grid_y = np.meshgrid(fine_x, fine_y)
    values = v0_on_plane(grid_x, grid_y)
    if np.nanmin(values) < mu:
        axes.contour(grid_x, grid_y, values, levels=[mu], colors='#1f3b99', linewidths=2.0)
        axes.contourf(grid_x, grid_y, values, levels=[np.nanmin(values) - 1.0, mu],
                      colors='none', hatches=['//'])
    axes.add_patch(Rectangle((target[0] - half[0], target[1] - half[1]), 2 * half[0],
                             2 * half[1], fill=False, edgecolor='black', linestyle='--'))
    axes.plot(x[certified], y[certified], '.', color='#1f3b99', markersize=3)
    wrong = certified & ~converged
    if np.any(wrong):
        axes.plot(x[wrong], y[wrong], 'kx', markersize=8)
    axes.plot([target[0]], [target[1]], marker='*', color='gold', markeredgecolor='black',
              markersize=14, linestyle='none')
    axes.set_xlabel(f'{names[0]}(0), rad')
    axes.set_ylabel(f'{names[1]}(0), rad')
    share = (f'{certified.sum() / converged.sum():.0%}' if converged.sum() else 'n/a')
    axes.set_title(f'{title}\ncertified {int(certified.sum())} of {int(converged.sum())} '
                   f'converged starts ({share}); mu = {mu:.3g} J', fontsize=9)
    axes.legend(handles=[Patch(color='#b8e0b0', label='converges, stays in A (simulated)'),
                         Patch(color='#f4b6b6', label='does not'),
                         Patch(facecolor='none', edgecolor='#1f3b99', hatch='//',
                               label='3.5: V0 < mu (certified)'),
                         Patch(facecolor='none', edgecolor='black', linestyle='--',
                               label='A: |x - x_bar| <= pi')],
                loc='lower left', fontsize=7, framealpha=0.9)
    figure.tight_layout()
    figure.savefig(path)
    return path


def gain_map_figure(path, x, y, maps, verdicts, names, title):
    """One heat map per metric over the two gain scales, the verdicts drawn over each.

    Args:
        path: PNG path.
        x, y: Per point values of the two axes.
        maps: Title -> per point values (NaN: never settled / missing).
        verdicts: Per point ``{'(3-40)': 'holds'|'fails'|'n/a', '(4-13)': ...}``.
        names: Axis labels.
        title: Figure title.

    Returns:
        str: ``path``.
    """
    from matplotlib.lines import Line2D

    figure = _figure(5.2 * len(maps), 4.8)
    pd_verdict = np.array([v['(3-40)'] for v in verdicts])
    lq_verdict = np.array([v['(4-13)'] for v in verdicts])
    for k, (name, values) in enumerate(maps.items()):
        axes = figure.add_subplot(1, len(maps), k + 1)
        xs, ys, matrix = _grid(x, y, values)
        mesh = axes.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(matrix),
                               shading='flat', cmap='viridis')
        axes.set_facecolor('#bbbbbb')       # never settled
        figure.colorbar(mesh, ax=axes, label=name)
        holds = lq_verdict == 'holds'
        axes.plot(x[holds], y[holds], 'o', markerfacecolor='none', markeredgecolor='white',
                  markersize=7)
        axes.plot(x[~holds], y[~holds], 'x', color='red', markersize=7)
        if np.any(pd_verdict != 'n/a'):
            _, _, certified = _grid(x, y, (pd_verdict == 'holds').astype(float))
            grid_x, grid_y = np.meshgrid(xs, ys)
            axes.contourf(grid_x, grid_y, certified, levels=[-0.5, 0.5], colors='none',
                          hatches=['\\\\'])
            axes.contour(grid_x, grid_y, certified, levels=[0.5], colors='white')
            note = '(3-40): hatched = not certified'
        else:
            note = '(3-40): n/a (law (3-19), gravity_bias current)'
        for centres, set_scale, axis in ((xs, axes.set_xscale, axes.xaxis),
                                         (ys, axes.set_yscale, axes.yaxis)):
            if _geometric(centres):
                set_scale('log')
            axis.set_ticks(centres, [f'{v:g}' for v in centres])
            axis.set_ticks([], minor=True)
        axes.set_xlabel(names[0])
        axes.set_ylabel(names[1])
        axes.set_title(f'{title}: {name} (grey: not settled by the end)\n{note}',
                       fontsize=9)
        axes.legend(handles=[
            Line2D([], [], marker='o', linestyle='none', markerfacecolor='none',
                   markeredgecolor='black', label='(4-13) holds'),
            Line2D([], [], marker='x', linestyle='none', color='red',
                   label='(4-13) fails')], loc='upper right', fontsize=7)
    figure.tight_layout()
    figure.savefig(path)
    return path


def robustness_figure(path, groups, metrics, data, scatter, scatter_data, title):
    """Histograms of each metric per group (log bins), and a scatter against a sample.

    Returns:
        str: ``path``.
    """
    panels = len(metrics) + (scatter is not None)
    figure = _figure(4.6 * panels, 4.0)
    colours = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e']
    for k, metric in enumerate(metrics):
        axes = figure.add_subplot(1, panels, k + 1)
        finite = [data[(g, metric)][np.isfinite(data[(g, metric)])] for g in groups]
        positive = np.concatenate(finite)
        positive = positive[positive > 0.0]
        if positive.size:
            bins = np.geomspace(positive.min(), positive.max() * 1.0001, 30)
            axes.set_xscale('log')
        else:
            bins = 30
        for label, values, colour in zip(groups, finite, colours):
            shown = values[values > 0.0] if positive.size else values
            axes.hist(shown, bins=bins, alpha=0.55, color=colour,
                      label=f'{label} (median {np.median(values):.3g})' if values.size
                      else str(label))
        axes.set_xlabel(metric)
        axes.set_ylabel('runs')
        axes.legend(fontsize=7)
        axes.set_title(f'{title}: {metric}', fontsize=9)
    if scatter is not None:
        axes = figure.add_subplot(1, panels, panels)
        for (label, (sample, values)), colour in zip(scatter_data.items(), colours):
            axes.plot(sample, values, '.', color=colour, label=str(label), alpha=0.7)
        axes.set_yscale('log')
        axes.set_xlabel(scatter)
        axes.set_ylabel(metrics[0])
        axes.legend(fontsize=7)
        axes.set_title(f'{metrics[0]} against {scatter}', fontsize=9)
    figure.tight_layout()
    figure.savefig(path)
    return path
