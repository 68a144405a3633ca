"""Dask preload of the embedded LocalCluster's workers (``preload=["batch._dask_setup"]``).

* imports neuromech and :mod:`batch.worker` when a worker starts (0.4 s), not on its first task;
* a worker *process* ignores SIGINT: Ctrl-C in a terminal reaches the whole process group, and
  the client, which handles it, closes the cluster itself (otherwise every worker would print
  its own KeyboardInterrupt traceback).
"""
import multiprocessing
import signal

from . import worker  # noqa: F401


def dask_setup(_worker) -> None:
    if multiprocessing.parent_process() is not None:  # a spawned worker, not the client's threads
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass
