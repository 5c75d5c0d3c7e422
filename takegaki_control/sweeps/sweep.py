"""Run a sweep: every point's scenario written, the unfinished points run, the table kept.

``run_sweep(spec, out_dir)``:

1. writes each point's scenario (``point_scenarios``) and claims ``out_dir``
   (``resume.claim``: a directory of another sweep is refused);
2. runs the points without a row in ``results.csv`` on the executor, each
   row appended as its run ends, with a progress bar;
3. once every point has its row: sorts the table by point, writes
   ``summary.json`` (runs, wall time, runs per second of this call, the
   executor) and the analysis and figures of the spec's ``analysis`` section.

Ctrl-C stops the executor and raises :class:`SweepInterrupted` after the rows
already written are safe; the next call with the same ``out_dir`` runs only
what is missing.
"""

from dataclasses import dataclass
import functools
import json
import os

from takegaki_control.errors import TakegakiError
from takegaki_control.sweeps.dask_executor import DaskExecutor
from takegaki_control.sweeps.point_runner import run_point
from takegaki_control.sweeps.point_scenarios import point_scenarios
from takegaki_control.sweeps.process_pool import ProcessPoolExecutor
from takegaki_control.sweeps.progress import Progress
from takegaki_control.sweeps.results_table import RESULTS_FILE, ResultsTable
from takegaki_control.sweeps.resume import claim

SUMMARY_FILE = 'summary.json'


class SweepInterrupted(TakegakiError):
    """Ctrl-C stopped a sweep; ``kept`` of ``total`` rows are in the table."""

    def __init__(self, kept, total, path):
        super().__init__(f'interrupted: {kept} of {total} rows kept in {path}; run the same '
                         'command again to finish the rest')
        self.kept, self.total, self.path = kept, total, path


@dataclass
class SweepOutcome:
    """What a finished ``run_sweep`` call did.

    Attributes:
        table_path: ``results.csv``.
        total: Points of the sweep.
        ran: Points run by this call (the others were already in the table).
        wall_time_s: Wall time of this call's runs, s.
        summary: The mapping written to ``summary.json``.
        analysis: The analysis result (``analysis.json``), or None.
    """

    table_path: str
    total: int
    ran: int
    wall_time_s: float
    summary: dict
    analysis: dict = None

    @property
    def runs_per_s(self):
        """float: Runs of this call per second of its wall time."""
        return self.ran / self.wall_time_s if self.wall_time_s > 0.0 else 0.0


def make_executor(serial=False, dask=None, workers=None):
    """The executor of the options: serial, Dask (address or 'local') or the process pool."""
    from takegaki_control.sweeps.executor import SerialExecutor

    if serial:
        return SerialExecutor()
    if dask is not None:
        return DaskExecutor(dask, workers)
    return ProcessPoolExecutor(workers)


def table_columns(spec, metric_columns):
    """The table's columns: point, sample, seed, the axes, the samples, metrics, verdict."""
    return (('point', 'sample', 'seed') + spec.axis_names + spec.sample_names
            + tuple(metric_columns) + ('passed', 'error', 'scenario'))


def run_sweep(spec, out_dir, executor=None, progress=True, analyse=True, stream=None):
    """Run (or finish) a sweep.

    Args:
        spec: ``SweepSpec``.
        out_dir: Output directory (created if missing).
        executor: An executor (default: the process pool over every core, or the
            spec's ``executor`` section).
        progress: Draw the progress bar on ``stream`` (default stderr).
        analyse: Write the analysis and figures when the table is complete.
        stream: Where the progress bar goes.

    Returns:
        SweepOutcome.

    Raises:
        ConfigError: A bad point or an ``out_dir`` of another sweep.
        SweepInterrupted: Ctrl-C; the finished rows are kept.
    """
    os.makedirs(out_dir, exist_ok=True)
    if executor is None:
        executor = make_executor(dask=spec.dask, workers=spec.workers)
    tasks, components = point_scenarios(spec, out_dir)
    metric_columns = spec.metric_columns(components)
    columns = table_columns(spec, metric_columns)
    table_path = os.path.join(out_dir, RESULTS_FILE)
    table = ResultsTable(table_path, columns)
    finished = claim(out_dir, spec.name, columns, tasks, table)
    todo = [task for task in tasks if task['point'] not in finished]
    bar = Progress(len(tasks), len(finished), stream=stream, enabled=progress)
    function = functools.partial(run_point, metric_columns=metric_columns, seed=spec.seed)

    def on_row(row):
        table.append(row)
        bar.update()

    table.open_for_append()
    interrupted = False
    try:
        executor.run(todo, function, on_row)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        table.close()
        table.cut_torn_line()
    bar.close()
    if interrupted:  # rows counted on disk: Ctrl-C can land between a row's write and bar.update
        raise SweepInterrupted(len(table.finished_points()), len(tasks), table_path)
    wall_time_s = bar.elapsed_s
    table.sort()
    summary = dict(executor.describe(), sweep=spec.name, points=len(tasks), ran=len(todo),
                   wall_time_s=wall_time_s,
                   runs_per_s=len(todo) / wall_time_s if wall_time_s > 0.0 else None,
                   table=RESULTS_FILE)
    with open(os.path.join(out_dir, SUMMARY_FILE), 'w', encoding='utf-8') as stream_out:
        json.dump(summary, stream_out, indent=2)
        stream_out.write('\n')
    outcome = SweepOutcome(table_path, len(tasks), len(todo), wall_time_s, summary)
    if analyse and spec.analysis['kind'] != 'none':
        from takegaki_control.sweeps.analyses import analyse_sweep
        outcome.analysis = analyse_sweep(spec, out_dir)
    return outcome
