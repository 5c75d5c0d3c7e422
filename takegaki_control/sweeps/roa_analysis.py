"""Region of attraction, certificate against simulation (§3.5 on a plane of start positions).

For a sweep of start positions over two task components of a joint PD law
(3-36) (``gravity_bias: target``), the §3.5 set M = {x in A : V0(x) < mu} is
computed once (``certificates.region_of_attraction``, the function behind
``takegaki check-gains``), and every row is marked:

- ``converged``: the row passed its pass criteria (the sweep file's: the run
  ended at the target and never left A = {|x_i - x_bar_i| <= pi});
- ``certified``: its start is in M (``RegionOfAttraction.contains``).

The certified area as a fraction of the simulated one is the count of
certified points over the count of converged points (the grid's cells have
equal areas). A certified point that does not stay in A is a bug in the
certificate or the simulation (§3.5 guarantees it); one that stays but does
not converge is listed too (convergence is proven only where V0 is convex on
A, ``converges``). Settings (``analysis:``): ``plane: [column, column]``, the
grid axes that set the two components, and ``components: [name, name]``,
the task components they set (the thesis's x = theta for S.I).
"""

import os

import numpy as np

from takegaki_control.certificates.gain_setup import gains_of, read_config, targets
from takegaki_control.certificates.region_of_attraction import region_of_attraction
from takegaki_control.errors import ConfigError
from takegaki_control.runners.scenario import Scenario
from takegaki_control.task import joint_space_map, TaskSpace
from takegaki_control.validation import mapping, string

KEYS = ('kind', 'plane', 'components')
FIGURE = 'region_of_attraction.png'


def _pair(field, value):
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(field, value, 'two names [first, second]')
    return [string(f'{field}[{i}]', entry, non_empty=True) for i, entry in enumerate(value)]


def certified_region(scenario_path):
    """(RegionOfAttraction, task space, joint map) of a point's scenario file."""
    setup, _ = read_config(scenario_path)
    model, servo = setup.model, setup.servo
    space = TaskSpace.from_spec(model, servo.system, servo.cylinder_centre)
    joint_map = joint_space_map(space)
    if joint_map is None or servo.gravity_bias == 'current':
        raise ConfigError('analysis.kind', 'region_of_attraction',
                          '3.5 is a condition of the joint PD law (3-36): the base needs a '
                          "joint servo system and gravity_bias 'target' or 'reference'")
    gains = gains_of(servo)
    target, _ = targets(setup, space, joint_map, None)
    inverse = np.linalg.inv(joint_map)
    damping = gains['Q2'] + inverse.T @ gains['Q1'] @ inverse     # (3-36)'s Q on y_dot
    region = region_of_attraction(model, gains['W'], target, joint_map,
                                  Q=0.5 * (damping + damping.T))
    return region, space, joint_map


def analyse_region(spec, out_dir, rows):
    """Mark every row certified/converged, write the figure; return the summary.

    Raises:
        ConfigError: Bad settings, or axes that do not set the named components.
    """
    from takegaki_control.sweeps.figures import region_figure

    settings = mapping('analysis', spec.analysis, KEYS)
    plane = _pair('analysis.plane', settings.get('plane'))
    components = _pair('analysis.components', settings.get('components', plane))
    for column in plane:
        if column not in spec.axis_names:
            raise ConfigError('analysis.plane', column,
                              f'not a grid axis of this sweep; axes: {list(spec.axis_names)}')
    region, space, joint_map = certified_region(os.path.join(out_dir, rows[0]['scenario']))
    index = []
    for name in components:
        if name not in space.names:
            raise ConfigError('analysis.components', name,
                              f'not a task component; components: {list(space.names)}')
        index.append(space.names.index(name))
    starts = []
    for row in rows:
        scenario = Scenario.from_file(os.path.join(out_dir, row['scenario']))
        q0 = scenario.initial_positions
        y0 = joint_map @ q0
        for column, i in zip(plane, index):
            if abs(y0[i] - row[column]) > 1e-9:
                raise ConfigError('analysis.components', components,
                                  f'axis {column} = {row[column]} but the start has '
                                  f'{space.names[i]} = {y0[i]}: the axes do not set them')
        starts.append(q0)
    certified = np.array([region.contains(q0) for q0 in starts])
    converged = np.array([bool(row['passed']) for row in rows])
    # The guaranteed claim: a start in M stays in A (max |y_i - y_ref_i| < half-width).
    stay_columns = [f'{space.names[i]}.max_error' for i in region.controlled]
    missing = [column for column in stay_columns if column not in rows[0]]
    if missing:
        raise ConfigError('metrics', missing, 'the region analysis needs these columns')
    stays = np.array([all(row[column] is not None and row[column] < region.half_width[i]
                          for column, i in zip(stay_columns, region.controlled))
                      for row in rows])
    points = [row['point'] for row in rows]
    left_box = [p for p, c, s in zip(points, certified, stays) if c and not s]
    not_converged = [p for p, c, v in zip(points, certified, converged) if c and not v]
    x = np.array([row[plane[0]] for row in rows], dtype=float)
    y = np.array([row[plane[1]] for row in rows], dtype=float)
    reference = joint_map @ starts[0]

    def v0_on_plane(grid_x, grid_y):
        values = np.empty(grid_x.shape)
        flat_y = np.repeat(reference[None], grid_x.size, axis=0)
        flat_y[:, index[0]] = grid_x.ravel()
        flat_y[:, index[1]] = grid_y.ravel()
        q = np.linalg.solve(joint_map, flat_y.T).T
        values.flat[:] = region.potential(q)
        return values

    target = region.target[index]
    half = region.half_width[index]
    figure = region_figure(os.path.join(out_dir, FIGURE), x, y, converged, certified,
                           v0_on_plane, region.mu, target, half, plane,
                           title=f'{spec.name}: start positions, simulation vs 3.5')
    count_converged = int(converged.sum())
    return {
        'kind': 'region_of_attraction',
        'plane': plane,
        'components': components,
        'points': len(rows),
        'converged_points': count_converged,
        'certified_points': int(certified.sum()),
        'certified_fraction_of_converged': (float(certified.sum()) / count_converged
                                            if count_converged else None),
        'certified_not_staying_in_box': left_box,
        'certified_not_converged': not_converged,
        'certificate': region.as_dict(),
        'claim': ('starts in {V0 < mu} converge (V0 convex on A, damped)' if region.converges
                  else 'starts in {V0 < mu} stay in A; convergence is not proven '
                  f'(V0 convex on A: {region.convex})'),
        'figure': os.path.basename(figure),
    }
