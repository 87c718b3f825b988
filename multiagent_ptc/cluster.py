# Copyright 2026 The multiagent_ptc Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Where a study's tasks run: in this process, in a local process pool, or on a Dask cluster.

A task is ``work(args)`` of a module-level function; its result depends on its arguments only, so
the results are the same wherever it runs, and :func:`run_tasks` hands them back in the order of
the tasks. On a cluster (``scheduler``: the address of a ``dask scheduler`` the user started, with
``dask worker`` processes on any number of machines that can import this package) the tasks are
sent to its workers; a worker that dies mid-study loses nothing (the scheduler runs its tasks
again on another worker), and the progress counts every task done across the cluster.
``distributed`` is an optional dependency (the ``cluster`` extra, which ``make venv`` installs).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Iterator, Sequence

from .core.errors import ConfigError

#: Seconds to wait for a scheduler to answer before ``--scheduler`` is refused (exit code 2).
CONNECT_TIMEOUT = 10.0


def connect(address: str):
    """
    Return a ``distributed.Client`` of the scheduler at ``address``.

    ConfigError (one line, exit code 2) when distributed is missing or nobody answers there.
    """
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            '--scheduler', 'needs the distributed package (pip install distributed)', address
        ) from None
    try:
        return Client(address, timeout=f'{CONNECT_TIMEOUT}s')
    except (OSError, TimeoutError, ValueError) as exc:
        why = ' '.join(str(exc).split()) or type(exc).__name__
        raise ConfigError(
            '--scheduler',
            f'no Dask scheduler answers there within {CONNECT_TIMEOUT:g} s ({why[:120]})',
            address,
        ) from None


def check_scheduler(scheduler: str) -> None:
    """Raise ConfigError (one line, exit code 2) unless a scheduler answers at ``scheduler``."""
    connect(scheduler).close()


def cluster_threads(scheduler: str) -> int:
    """Return how many tasks the cluster at ``scheduler`` runs at once (its workers' threads)."""
    client = connect(scheduler)
    try:
        return max(1, sum(client.nthreads().values()))
    finally:
        client.close()


def run_tasks(
    work: Callable[[Any], Any],
    tasks: Sequence[Any],
    jobs: int = 1,
    scheduler: str | None = None,
    done: Callable[[Any], None] | None = None,
) -> Iterator[Any]:
    """
    Yield ``work(task)`` for every task, in the order of ``tasks``.

    ``jobs`` > 1: a local pool of that many processes; ``scheduler``: a Dask cluster (``jobs`` is
    then its workers' business). ``done(result)`` hears of each result as it is ready, in any
    order: a cluster finishes tasks out of order, and the progress should say so at once.
    """
    if scheduler is not None:
        yield from _on_cluster(work, tasks, scheduler, done)
        return
    if jobs <= 1 or len(tasks) <= 1:
        for task in tasks:
            result = work(task)
            if done is not None:
                done(result)
            yield result
        return
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
        for result in pool.map(work, tasks):
            if done is not None:
                done(result)
            yield result


def _on_cluster(work, tasks, scheduler: str, done) -> Iterator[Any]:
    from distributed import as_completed

    client = connect(scheduler)
    try:
        # pure=False: every task is its own key, also where two tasks' arguments are equal
        futures = client.map(work, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: dict[int, Any] = {}
        nxt = 0
        for future in as_completed(futures):
            results[index[future.key]] = result = future.result()
            future.release()
            if done is not None:
                done(result)
            while nxt in results:
                yield results.pop(nxt)
                nxt += 1
    finally:
        client.close()
