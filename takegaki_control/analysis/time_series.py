"""The time series of one servo run, whatever produced it (in-process runner, bag replay).

A series is a set of named columns sampled once per servo cycle, plus the
names of the task components and joints and free-form metadata (scenario
name, servo period, units). Build it from per-cycle dict rows with
:class:`TimeSeriesBuilder` (or :meth:`TimeSeries.from_rows`); save and load
it as ``.npz``.

Known columns (``COLUMNS``; m task components, n joints, N samples):

==================== ======== ===============================================
column               shape    content
==================== ======== ===============================================
t_s                  (N,)     servo time of the state, s (required)
q, q_dot             (N, n)   joint positions (rad, m), velocities
torque               (N, n)   commanded joint torques, N m
torque_unclamped     (N, n)   the law's torques before effort limits, N m
saturated            (N, n)   per joint, whether the command was clamped
y, y_dot             (N, m)   task value and rate
y_ref, y_ref_dot,    (N, m)   reference sample
y_ref_ddot
error                (N, m)   y - y_ref
integral             (N, m)   running integral of the error
potential_energy     (N,)     1/2 e^T W e (K2 with adaptation), J
kinetic_energy       (N,)     1/2 x_dot^T R(x) x_dot, J
lyapunov             (N,)     H-bar (see the runner), J
K1, K2, K3           (N,m,m)  adaptive gains after the cycle's update
k                    (N, m)   adaptive disturbance compensation
crank_angle          (N,)     crank potentiometer reading, rad (NaN: none)
hand_position        (N, 3)   hand reference point in the base frame, m
cycle_latency_s      (N,)     state-to-command latency (in-process: compute time), s
missed               (N,)     whether the cycle missed its deadline
answered             (N,)     whether the servo's answer to the state is known
                              (bag replay: a command with its stamp recorded);
                              a series with this column may have gaps
==================== ======== ===============================================

Other column names are accepted and stored as given (stacked row-wise).
"""

import json
import math

import numpy as np

from takegaki_control.errors import InputError
from takegaki_control.validation import wrap_angle

# column -> (shape kind, dtype); kinds: scalar, joint, task, task_matrix, point.
COLUMNS = {
    't_s': ('scalar', np.float64),
    'q': ('joint', np.float64),
    'q_dot': ('joint', np.float64),
    'torque': ('joint', np.float64),
    'torque_unclamped': ('joint', np.float64),
    'saturated': ('joint', np.bool_),
    'y': ('task', np.float64),
    'y_dot': ('task', np.float64),
    'y_ref': ('task', np.float64),
    'y_ref_dot': ('task', np.float64),
    'y_ref_ddot': ('task', np.float64),
    'error': ('task', np.float64),
    'integral': ('task', np.float64),
    'potential_energy': ('scalar', np.float64),
    'kinetic_energy': ('scalar', np.float64),
    'lyapunov': ('scalar', np.float64),
    'K1': ('task_matrix', np.float64),
    'K2': ('task_matrix', np.float64),
    'K3': ('task_matrix', np.float64),
    'k': ('task', np.float64),
    'crank_angle': ('scalar', np.float64),
    'hand_position': ('point', np.float64),
    'cycle_latency_s': ('scalar', np.float64),
    'missed': ('scalar', np.bool_),
    'answered': ('scalar', np.bool_),
}

_METADATA_KEY = '__metadata__'


def _row_shape(kind, task_size, joint_size):
    return {'scalar': (), 'joint': (joint_size,), 'task': (task_size,),
            'task_matrix': (task_size, task_size), 'point': (3,)}[kind]


class TimeSeries:
    """Per-cycle columns of one run.

    Args:
        columns: Mapping column name -> array with the sample axis first.
        component_names: Task component names (m), in column order.
        joint_names: Joint names (n), in column order.
        metadata: JSON-serialisable mapping (scenario, period_s, units ...).

    Raises:
        InputError: ``t_s`` is missing or decreasing, a column has the wrong
            number of samples or a known column the wrong shape (field
            ``series.<column>``).
    """

    def __init__(self, columns, component_names, joint_names=(), metadata=None):
        self.component_names = tuple(component_names)
        self.joint_names = tuple(joint_names)
        self.metadata = dict(metadata or {})
        if 't_s' not in columns:
            raise InputError('series.t_s', None, 'every time series needs a t_s column')
        self._columns = {}
        t_s = np.asarray(columns['t_s'], dtype=np.float64)
        if t_s.ndim != 1:
            raise InputError('series.t_s', t_s.shape, 'expected a 1-D array of times')
        if t_s.size > 1 and np.any(np.diff(t_s) < 0.0):
            raise InputError('series.t_s', None, 'times must not decrease')
        count = t_s.size
        m, n = len(self.component_names), len(self.joint_names)
        for name, values in columns.items():
            if name in COLUMNS:
                kind, dtype = COLUMNS[name]
                array = np.asarray(values, dtype=dtype)
                expected = (count,) + _row_shape(kind, m, n)
                if kind == 'joint' and not n:
                    expected = (count,) + array.shape[1:2]
                if array.shape != expected:
                    raise InputError(f'series.{name}', array.shape, f'expected shape {expected}')
            else:
                array = np.asarray(values)
                if array.ndim == 0 or array.shape[0] != count:
                    raise InputError(f'series.{name}', array.shape,
                                     f'expected {count} samples along the first axis')
            self._columns[name] = array

    @classmethod
    def from_rows(cls, rows, component_names, joint_names=(), metadata=None):
        """Build from an iterable of per-cycle dict rows (see :class:`TimeSeriesBuilder`)."""
        builder = TimeSeriesBuilder(component_names, joint_names, metadata)
        for row in rows:
            builder.append(row)
        return builder.build()

    # --- access ---------------------------------------------------------------------------

    def __len__(self):
        """Return the number of samples."""
        return self._columns['t_s'].size

    def __contains__(self, name):
        """Whether the series has column ``name``."""
        return name in self._columns

    def __getitem__(self, name):
        """Return column ``name`` (the stored array; do not modify it)."""
        try:
            return self._columns[name]
        except KeyError:
            raise InputError('series', name,
                             f'no such column; columns are {sorted(self._columns)}') from None

    def get(self, name, default=None):
        """Return column ``name`` or ``default``."""
        return self._columns.get(name, default)

    @property
    def columns(self):
        """Column names, sorted (tuple of str)."""
        return tuple(sorted(self._columns))

    @property
    def t_s(self):
        """np.ndarray: Sample times, s."""
        return self._columns['t_s']

    def component_index(self, name):
        """Return the column index of task component ``name``.

        Raises:
            InputError: No such component (field ``component``).
        """
        try:
            return self.component_names.index(name)
        except ValueError:
            raise InputError('component', name,
                             f'expected one of {list(self.component_names)}') from None

    def task_error(self):
        """(samples, m) task error: the ``error`` column, else y - y_ref.

        Components listed in ``metadata['periodic_components']`` (angles such
        as a cylindrical phi) take the difference modulo 2 pi, as the servo does.
        """
        if 'error' in self:
            return self['error']
        error = self['y'] - self['y_ref']
        for name in self.metadata.get('periodic_components', ()):
            i = self.component_index(name)
            error[:, i] = wrap_angle(error[:, i])
        return error

    def window(self, start_s=-math.inf, end_s=math.inf):
        """Return the samples with ``start_s <= t_s <= end_s`` as a new series."""
        mask = (self.t_s >= start_s) & (self.t_s <= end_s)
        return self.select(mask)

    def select(self, mask):
        """Return the samples where the boolean ``mask`` (N,) is true as a new series."""
        mask = np.asarray(mask, dtype=bool)
        return TimeSeries({name: values[mask] for name, values in self._columns.items()},
                          self.component_names, self.joint_names, self.metadata)

    # --- storage --------------------------------------------------------------------------

    def save(self, path):
        """Write the series to ``path`` (``.npz``, compressed; no pickles)."""
        header = {'component_names': list(self.component_names),
                  'joint_names': list(self.joint_names), 'metadata': self.metadata}
        arrays = dict(self._columns)
        arrays[_METADATA_KEY] = np.array(json.dumps(header))
        with open(path, 'wb') as stream:
            np.savez_compressed(stream, **arrays)

    @classmethod
    def load(cls, path):
        """Read a series written by :meth:`save`.

        Raises:
            InputError: The file is not such a series (field ``series``).
        """
        with np.load(path, allow_pickle=False) as data:
            if _METADATA_KEY not in data.files:
                raise InputError('series', str(path), 'not a time series written by save()')
            header = json.loads(str(data[_METADATA_KEY]))
            columns = {name: data[name] for name in data.files if name != _METADATA_KEY}
        return cls(columns, header['component_names'], header['joint_names'],
                   header['metadata'])


class TimeSeriesBuilder:
    """Collects per-cycle dict rows into a :class:`TimeSeries`.

    A row maps column names to one sample each (a number or an array of the
    column's row shape). Rows may omit columns: a column missing from some
    rows is filled there with NaN (False for boolean columns), so a bag
    replay can append what each message gives. Appending is cheap (the
    values are kept by reference and stacked once in :meth:`build`), so the
    caller must not modify an array after appending it.

    Args:
        component_names: Task component names (m).
        joint_names: Joint names (n).
        metadata: Mapping stored with the series.
    """

    def __init__(self, component_names, joint_names=(), metadata=None):
        self.component_names = tuple(component_names)
        self.joint_names = tuple(joint_names)
        self.metadata = dict(metadata or {})
        self._lists = {}
        self._count = 0

    def __len__(self):
        """Return the number of rows appended."""
        return self._count

    def append(self, row):
        """Add one cycle's samples.

        Raises:
            InputError: ``row`` is not a mapping or has no ``t_s``.
        """
        if not isinstance(row, dict):
            raise InputError('series.row', row, 'expected a mapping column -> value')
        if 't_s' not in row:
            raise InputError('series.row.t_s', None, 'every row needs its time t_s')
        index = self._count
        lists = self._lists
        if row.keys() == lists.keys():  # the per-cycle fast path: same columns as before
            for name, value in row.items():
                lists[name].append(value)
            self._count = index + 1
            return
        for name, value in row.items():
            column = lists.get(name)
            if column is None:
                column = lists[name] = [None] * index
            column.append(value)
        self._count = index + 1
        for name, column in lists.items():
            if len(column) < self._count:
                column.append(None)

    def build(self):
        """Stack the rows into a :class:`TimeSeries`."""
        m, n = len(self.component_names), len(self.joint_names)
        columns = {}
        for name, values in self._lists.items():
            columns[name] = self._stack(name, values, m, n)
        if not columns:
            columns['t_s'] = np.zeros(0)
        return TimeSeries(columns, self.component_names, self.joint_names, self.metadata)

    @staticmethod
    def _stack(name, values, m, n):
        if name in COLUMNS:
            kind, dtype = COLUMNS[name]
        else:
            kind, dtype = None, None
        if all(value is not None for value in values):
            try:
                return np.array(values, dtype=dtype)
            except (TypeError, ValueError):
                raise InputError(f'series.{name}', None,
                                 'rows give values of different shapes') from None
        sample = next(value for value in values if value is not None)
        shape = np.shape(sample) if kind is None else _row_shape(kind, m, n)
        if kind == 'joint' and not n:
            shape = np.shape(sample)
        fill = False if dtype is np.bool_ else np.nan
        filler = np.full(shape, fill, dtype=dtype if dtype is not None else np.float64)
        return np.array([filler if value is None else value for value in values], dtype=dtype)
