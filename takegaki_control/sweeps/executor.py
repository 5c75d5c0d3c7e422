"""How a sweep's points are run: a small base and the serial executor.

An executor takes the tasks still to run and a picklable function of one
task (``functools.partial(run_point, ...)``) and hands each finished row to
``on_row`` as soon as it exists, in any order. On Ctrl-C it stops its
workers and lets ``KeyboardInterrupt`` through; the rows handed over so far
are kept by the caller. The executors: :class:`SerialExecutor` (one after
another, in this process), ``process_pool.ProcessPoolExecutor`` (default) and
``dask_executor.DaskExecutor`` (``--dask``).
"""


class Executor:
    """Base of the executors: ``run(tasks, function, on_row)``; ``describe()`` for the log."""

    name = 'executor'
    workers = 1

    def run(self, tasks, function, on_row):
        """Run ``function(task)`` for every task, calling ``on_row(row)`` as each finishes."""
        raise NotImplementedError

    def describe(self):
        """dict: What ran the sweep (for ``summary.json``)."""
        return {'executor': self.name, 'workers': self.workers}


class SerialExecutor(Executor):
    """Every point one after another in this process (the reference for the speed-up)."""

    name = 'serial'

    def run(self, tasks, function, on_row):
        """Run the tasks in order."""
        for task in tasks:
            on_row(function(task))
