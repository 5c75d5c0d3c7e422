"""Sweeps: many in-process runs of one scenario over varied values, one table of rows.

``takegaki sweep SPEC.yaml --out DIR`` (``docs/sweeps.md``): a sweep file
(:class:`SweepSpec`) names a base scenario, the axes and samples to vary,
the metrics to keep and a run budget; :func:`run_sweep` writes every point's
scenario, runs the points on a process pool (or serially, or on a Dask
cluster), appends one row per run to ``DIR/results.csv``, resumes where a
stopped call left off, and draws the spec's analysis beside the table.
"""

from takegaki_control.sweeps.spec import SweepSpec
from takegaki_control.sweeps.sweep import make_executor, run_sweep, SweepInterrupted

__all__ = ['SweepSpec', 'SweepInterrupted', 'make_executor', 'run_sweep']
