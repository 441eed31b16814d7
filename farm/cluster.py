"""The Dask client: a LocalCluster on this machine by default, or an existing scheduler.

``connect(scheduler=None, workers=2)`` is a context manager yielding a ``distributed.Client``.
Without ``scheduler`` it starts ``LocalCluster(n_workers=workers, threads_per_worker=1)``
(processes; scheduler, workers and its HTTP endpoint on 127.0.0.1, random ports) and closes it on exit; with
``scheduler="tcp://head:8786"`` it connects to the cluster that ``dask scheduler`` /
``dask worker`` built and leaves it running. One thread per worker: every task is a whole
render subprocess, so a worker should run one at a time.
"""
from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int = 2, timeout_s: float = 60):
    from distributed import Client, LocalCluster
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if scheduler:
        client = Client(scheduler, timeout=timeout_s)
        try:
            yield client
        finally:
            client.close()
        return
    if root not in sys.path:          # spawned workers inherit sys.path: farm must import there
        sys.path.insert(0, root)
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0")
    try:
        client = Client(cluster, timeout=timeout_s)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
