"""Run a per-tile function over a tile plan in a thread pool.

The kernels release the GIL (``nogil=True``), so plain threads shade tiles
in parallel with no copies between processes. Reading and writing go through
callbacks guarded by one lock (GDAL datasets are not thread-safe); progress
is reported through a callback, never printed here.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from collections.abc import Callable, Sequence

from .errors import InputError
from .tiling import Tile


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_tiles(tiles: Sequence[Tile], read: Callable, compute: Callable, write: Callable,
              workers: int | None = None, progress: Callable[[int, int], None] | None = None):
    """For each tile: ``write(tile, compute(read(tile), tile))``.

    ``read`` and ``write`` are called under one lock; ``compute`` runs
    unlocked in up to ``workers`` threads. The first exception raised by any
    tile cancels the tiles not yet started and is re-raised here;
    ``KeyboardInterrupt`` does the same.
    """
    workers = workers or default_workers()
    lock = threading.Lock()
    total = len(tiles)
    done = 0

    def one(tile):
        with lock:
            data = read(tile)
        result = compute(data, tile)
        with lock:
            write(tile, result)

    if workers == 1 or total <= 1:
        for tile in tiles:
            one(tile)
            done += 1
            if progress:
                progress(done, total)
        return
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="demshade")
    try:
        pending = {pool.submit(one, t) for t in tiles}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_EXCEPTION, timeout=0.2)
            for f in finished:
                f.result()  # re-raises a tile's exception
                done += 1
                if progress:
                    progress(done, total)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _remote_tile(model_compute, reader, tile):
    """On a Dask worker: read the tile's window there and shade it."""
    return model_compute(reader(tile), tile)


def run_tiles_dask(tiles: Sequence[Tile], reader: Callable, compute: Callable, write: Callable,
                   client, progress: Callable[[int, int], None] | None = None,
                   in_flight: int | None = None):
    """:func:`run_tiles` on a Dask cluster: the same tiles as distributed tasks.

    ``reader(tile)`` runs on the workers (it must open the raster itself, so
    the path must be readable there); ``compute`` is shipped once; results
    come back to this process, where ``write`` writes them by window (one
    writer). At most ``in_flight`` tiles (default: twice the cluster's
    threads) are pending at a time, which bounds the memory held here.
    """
    from distributed import as_completed

    total = len(tiles)
    threads = sum(client.nthreads().values()) or 1
    in_flight = in_flight or 2 * threads
    [fn] = client.scatter([compute], broadcast=True)
    [rd] = client.scatter([reader], broadcast=True)
    queue = list(tiles)
    futures = {}

    def submit():
        tile = queue.pop(0)
        fut = client.submit(_remote_tile, fn, rd, tile, pure=False)
        futures[fut] = tile

    for _ in range(min(in_flight, len(queue))):
        submit()
    done = 0
    pending = as_completed(list(futures))
    try:
        for fut in pending:
            tile = futures.pop(fut)
            write(tile, fut.result())
            done += 1
            if progress:
                progress(done, total)
            if queue:
                submit()
                pending.add(list(futures)[-1])
    except BaseException:
        client.cancel(list(futures))
        raise


class DaskRunner:
    """Runs a tile plan on a Dask cluster with :func:`run_tiles_dask`; closes what it opened."""

    def __init__(self, client, reader, own):
        self.client, self.reader, self.own = client, reader, own

    def __call__(self, tiles, compute, write, progress):
        run_tiles_dask(tiles, self.reader, compute, write, self.client, progress)

    def close(self):
        if self.own:
            cluster = self.client.cluster
            self.client.close()
            if cluster is not None:
                cluster.close()


def dask_runner(scheduler, reader: Callable, workers: int) -> DaskRunner:
    """A :class:`DaskRunner` for ``scheduler``: a ``distributed.Client``, an address
    (``tcp://host:8786``) or ``"local"`` (a ``LocalCluster`` of ``workers`` processes).
    ``reader(tile)`` must be picklable and open the raster itself (it runs on the workers).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("running on a Dask cluster needs the optional extra: "
                         "pip install 'demshade[dask]'") from None
    if not isinstance(scheduler, str):
        return DaskRunner(scheduler, reader, own=False)
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return DaskRunner(Client(cluster), reader, own=True)
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as e:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({e}); check the "
                         "address (tcp://host:8786)") from None
    return DaskRunner(client, reader, own=True)
