"""Run a sweep on a Dask distributed cluster (``takegaki sweep --dask ADDRESS``).

Dask's own API does the scheduling: a ``distributed.Client`` connects to the
scheduler at ADDRESS (``tcp://host:8786``; or, with ``local``, to a
``distributed.LocalCluster`` of ``workers`` single-threaded worker processes
started here on the loopback, no dashboard), ``Client.map`` submits one
future per point (``pure=False``: each is run, never taken from a cache) and
``distributed.as_completed`` yields them as they finish. Each worker runs
the same in-process runner as the process pool (``point_runner.run_point``),
so the rows are identical; the workers need this package installed (the same
version) and the scenarios' URDF paths readable. On Ctrl-C the futures are
cancelled and the client (and a local cluster) closed.
"""

from takegaki_control.sweeps.executor import Executor
from takegaki_control.sweeps.process_pool import default_workers

LOCAL = 'local'


class DaskExecutor(Executor):
    """A Dask distributed cluster.

    Args:
        address: Scheduler address, or 'local' for a ``LocalCluster`` started here.
        workers: Worker processes of a local cluster (default every core).
    """

    name = 'dask'

    def __init__(self, address, workers=None):
        self.address = address
        self.workers = default_workers() if workers is None else int(workers)

    def describe(self):
        """dict: Executor, address and (local cluster) workers."""
        return {'executor': self.name, 'address': self.address,
                'workers': self.workers if self.address == LOCAL else None}

    def run(self, tasks, function, on_row):
        """Submit every task as a future and hand over each row as its future completes."""
        import distributed

        if not tasks:
            return
        cluster = None
        if self.address == LOCAL:
            cluster = distributed.LocalCluster(
                n_workers=min(self.workers, len(tasks)), threads_per_worker=1,
                processes=True, host='127.0.0.1', dashboard_address=None)
            client = distributed.Client(cluster)
        else:
            client = distributed.Client(self.address)
        futures = []
        try:
            futures = client.map(function, tasks, pure=False)
            for future in distributed.as_completed(futures):
                on_row(future.result())
        except BaseException:
            client.cancel(futures)
            raise
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
