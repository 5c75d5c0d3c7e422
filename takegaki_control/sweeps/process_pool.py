"""The default executor: a local pool of worker processes, one per core.

``multiprocessing.Pool`` with one task at a time per worker
(``imap_unordered``, chunk size 1), so rows arrive as runs end. Workers
ignore SIGINT: Ctrl-C reaches the sweep's own process, which terminates the
pool (runs under way are dropped and run again next time) and keeps every
row already written.
"""

import multiprocessing
import os
import signal

from takegaki_control.sweeps.executor import Executor


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def default_workers():
    """The cores this process may use (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:      # not on Linux
        return max(1, os.cpu_count() or 1)


class ProcessPoolExecutor(Executor):
    """A ``multiprocessing.Pool`` of ``workers`` processes (default: every core).

    Args:
        workers: Worker processes, or None for :func:`default_workers`.
    """

    name = 'process_pool'

    def __init__(self, workers=None):
        self.workers = default_workers() if workers is None else int(workers)

    def run(self, tasks, function, on_row):
        """Run the tasks on the pool; terminate it on Ctrl-C."""
        if not tasks:
            return
        context = multiprocessing.get_context('fork' if os.name == 'posix' else 'spawn')
        pool = context.Pool(min(self.workers, len(tasks)), initializer=_ignore_sigint)
        try:
            for row in pool.imap_unordered(function, tasks, chunksize=1):
                on_row(row)
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()
