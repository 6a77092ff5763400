"""Where a sweep's episodes run: in this process, in joblib (loky) processes, or on an
existing Dask cluster; each yields the rows as the episodes finish."""

from __future__ import annotations

from collections.abc import Iterator

from joblib import Parallel, delayed

from handover_drake.apps.sweep.episodes import run_episode
from handover_drake.errors import HandoverError

#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = 10.0


def run_episodes(tasks: list, jobs: int, client=None,
                 address: str | None = None) -> tuple[Iterator[dict], str]:
    """The rows of ``tasks`` (``run_episode`` arguments) as they finish, and the backend's
    name: on the Dask ``client`` (of the scheduler at ``address``) if given, else in
    ``jobs`` processes when there is more than one task, else in this process."""
    if client is not None:
        return _run_dask(tasks, client), f"dask:{address}"
    if jobs > 1 and len(tasks) > 1:
        return _run_joblib(tasks, int(jobs)), f"joblib:{jobs}"
    return _run_serial(tasks), "serial"


def describe_backend(backend: str) -> str:
    """Where the episodes ran, in words, from :func:`run_episodes`'s backend name:
    "in this process", "on N local processes" or "on the Dask cluster at ADDRESS"."""
    kind, _, detail = backend.partition(":")
    if kind == "joblib":
        return f"on {detail} local processes"
    if kind == "dask":
        return f"on the Dask cluster at {detail}"
    return "in this process"


def _run_serial(tasks) -> Iterator[dict]:
    for task in tasks:
        yield run_episode(*task)


def _run_joblib(tasks, jobs: int) -> Iterator[dict]:
    parallel = Parallel(n_jobs=jobs, return_as="generator_unordered", backend="loky")
    yield from parallel(delayed(run_episode)(*task) for task in tasks)


def connect_dask(address: str):
    """A ``dask.distributed.Client`` of the scheduler at ``address``; a clean error if none."""
    # lazy import: dask.distributed is slow to import and only a scheduler address needs it
    from dask.distributed import Client

    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise HandoverError(
            f"cannot connect to the Dask scheduler at {address!r}: {exc}. Start one "
            "(`dask scheduler` and `dask worker ADDRESS`) or check the address"
        ) from None


def _run_dask(tasks, client) -> Iterator[dict]:
    # lazy import: dask.distributed is slow to import and only a scheduler address needs it
    from dask.distributed import as_completed

    try:
        futures = [client.submit(run_episode, *task, pure=False) for task in tasks]
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()
