"""Where tiled bakes and variant batches run: a Dask ``distributed`` client.

``connect(scheduler)`` yields a ``distributed.Client``:

* ``"threads"`` (the default): a ``LocalCluster`` of one worker in this process with one
  thread per core. Tiles share this process's memory and kernel thread pool.
* ``"processes"``: a ``LocalCluster`` of one single-thread worker process per core (each with
  ``TEXGRAPH_THREADS=1``, so kernels do not oversubscribe the cores), on loopback.

Local clusters serve their dashboard on a free port (``dashboard_link``).
* ``"tcp://HOST:PORT"`` (or ``tls://``...): a cluster someone started (``dask scheduler``,
  ``dask worker tcp://HOST:PORT``; docs/scale.md). Connecting gives up after
  ``connect_timeout`` seconds with a ScaleError naming the address.

Why Dask: it is the scheduler the PyData world already runs (LocalCluster on a laptop, the
same code on Kubernetes / HPC / cloud clusters through dask-jobqueue, dask-kubernetes...), it
retries tasks whose worker died, and it has a dashboard; texgraph adds no scheduler of its own.

``warm(client, payload)`` bakes a 4 x 4 region of the graph on every worker once, so each
worker compiles (or loads from its numba cache) the kernels the graph needs before the first
tile is timed.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from texgraph.kernels.parallel import threads

LOCAL = ("threads", "processes")


class ScaleError(ValueError):
    """A tiled bake or batch cannot run: a missing dependency, a bad scheduler address, an
    output folder holding another job... The message says what and how to fix it."""


def require() -> None:
    """ScaleError unless dask, distributed and zarr are importable."""
    missing = []
    for name in ("dask", "distributed", "zarr"):
        try:
            __import__(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise ScaleError(f"tiled bakes and batches need {', '.join(missing)}: install "
                         "texgraph[scale] (pip install 'texgraph[scale]')")


def _local_cluster(kind: str, workers: int | None):
    from distributed import LocalCluster

    cores = threads()
    address = ":0"  # a free port: clusters running side by side never fight over :8787
    if kind == "threads":
        return LocalCluster(n_workers=1, threads_per_worker=workers or cores, processes=False,
                            dashboard_address=address)  # in-process (inproc://) transport
    n = workers or cores
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                        dashboard_address=address, host="127.0.0.1",
                        env={"TEXGRAPH_THREADS": "1"}, silence_logs=40)


@contextlib.contextmanager
def connect(scheduler: str | None = None, *, workers: int | None = None,
            connect_timeout: float = 5.0) -> Iterator:
    """A ``distributed.Client`` for ``scheduler`` (module doc); closed (and a local cluster
    shut down) when the block ends. ``workers``: local workers (processes) or threads."""
    require()
    from distributed import Client

    spec = scheduler or "threads"
    if spec in LOCAL:
        cluster = _local_cluster(spec, workers)
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    if "://" not in spec:
        raise ScaleError(f"unknown scheduler {spec!r}: use threads, processes or the address "
                         "of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    try:
        client = Client(spec, timeout=connect_timeout)
    except (OSError, TimeoutError) as exc:
        raise ScaleError(f"cannot reach the Dask scheduler at {spec} within "
                         f"{connect_timeout:g} s ({type(exc).__name__}: {exc}); start one "
                         "with `dask scheduler` and workers with `dask worker ADDRESS`"
                         ) from None
    with client:
        yield client


def dashboard_link(client) -> str | None:
    """The Dask dashboard URL of the client's cluster, when it serves one."""
    try:
        link = client.dashboard_link
    except Exception:  # noqa: BLE001  (no dashboard: bokeh missing or disabled)
        return None
    return link or None


def _warm_worker(payload) -> int:
    from texgraph.scale.tiles import bake_region

    bake_region(payload, (0, 0, min(4, payload.width), min(4, payload.height)))
    return os.getpid()


def warm(client, payload) -> int:
    """Compile the graph's kernels on every worker (module doc); the number of workers."""
    return len(client.run(_warm_worker, payload))
