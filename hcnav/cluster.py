"""Pools of trial workers for the long jobs (``hcnav characterize``, ``hcnav eval``): local, or on a
Ray cluster, behind one ``multiprocessing.Pool`` API (``imap``, ``imap_unordered``, context manager).

    --cluster ray://HOST:PORT   a running cluster's Ray Client address (``ray start --head`` serves
                                it on port 10001); the hcnav sources travel with the job
    --cluster auto              a local Ray started by the command (``workers`` CPUs), stopped at the end

Every trial is deterministic and each command gathers its results in a fixed order, so a local pool
and a cluster give the same result files for the same seed (README and docs/characterization.md:
the cluster set-up).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from multiprocessing.pool import ThreadPool
from pathlib import Path
from typing import Callable, Iterable, Iterator

REPO = Path(__file__).resolve().parents[1]
# What a cluster's machines do not need of the working tree (it is uploaded with every job)
UPLOAD_EXCLUDES = [".git", ".venv", "out", ".cache", "*.png", "*.mcap", "benchmarks/results"]


class ClusterError(RuntimeError):
    """The Ray cluster asked for cannot be used (not installed, unreachable, bad address)."""


def check_address(cluster: str | None) -> str | None:
    """``cluster`` when it is None, ``auto`` or ``ray://HOST:PORT``; a ClusterError otherwise."""
    if cluster is None or cluster == "auto":
        return cluster
    if not cluster.startswith("ray://") or not cluster[len("ray://"):].rpartition(":")[2].isdigit():
        raise ClusterError(f"--cluster wants ray://HOST:PORT or auto, got {cluster!r}")
    return cluster


def _connect(cluster: str, workers: int) -> None:
    try:
        import ray
    except ImportError as exc:
        raise ClusterError(f"--cluster needs Ray: pip install 'hcnav[cluster]' ({exc})") from exc
    try:
        if cluster == "auto":
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            # the hcnav sources travel with the job; the cluster's machines need hcnav's dependencies
            ray.init(address=cluster, log_to_driver=False,
                     runtime_env={"working_dir": str(REPO), "excludes": UPLOAD_EXCLUDES})
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise ClusterError(f"cannot use the Ray cluster {cluster}: {exc}") from exc


@contextlib.contextmanager
def worker_pool(workers: int, cluster: str | None = None, *, threads: bool = False,
                initializer: Callable | None = None, initargs: tuple = ()) -> Iterator:
    """A pool of ``workers``: with ``cluster`` None local, as threads (``threads``: for tasks that
    start their own processes) or spawned processes; otherwise Ray actors on the cluster
    (``ray.util.multiprocessing.Pool``), Ray being shut down when the pool closes. ``initializer``
    runs once in every worker."""
    check_address(cluster)
    if cluster is None:
        pool = (ThreadPool(workers, initializer=initializer, initargs=initargs) if threads else
                mp.get_context("spawn").Pool(workers, initializer=initializer, initargs=initargs))
        with pool:
            yield pool
        return
    _connect(cluster, workers)
    import ray
    from ray.util.multiprocessing import Pool as RayPool

    try:
        with RayPool(processes=workers, initializer=initializer, initargs=initargs) as pool:
            yield pool
    finally:
        ray.shutdown()


def raising(results: Iterable, what: str = "a trial") -> Iterator:
    """The pool's results, raising a task's error where a pool hands it back as a value (Ray's
    ``PoolTaskError``) instead of raising it."""
    for result in results:
        if isinstance(result, BaseException):
            raise RuntimeError(f"{what} failed in its worker: {result}") from result
        yield result
