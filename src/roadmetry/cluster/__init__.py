# SPDX-License-Identifier: BSD-3-Clause
"""Work on a Dask distributed cluster (``pip install 'roadmetry[dask]'``).

:func:`cluster_client` gives the :class:`distributed.Client` a job runs on: the caller's
own, one connected to an existing scheduler (``--scheduler``, ``run.scheduler``, or Dask's
``scheduler-address`` setting, which the ``DASK_SCHEDULER_ADDRESS`` variable sets), or a
local cluster of ``workers`` processes started for the job and closed after it. Without
any of these it gives None and the job runs in this process, with no Dask imported.

:func:`ordered_results` gathers tasks' results in the order they were submitted, releasing
each once consumed, so the client holds one result at a time. Tasks are pure functions of
files every worker can read; a worker that dies has its tasks rerun elsewhere by the
scheduler (``distributed.scheduler.allowed-failures``), with the same result.
"""

from __future__ import annotations

import contextlib
import logging
import os

from roadmetry.checks import count
from roadmetry.errors import ConfigError, require

log = logging.getLogger(__name__)

#: Give as ``client`` to run in this process whatever the settings and the environment say
#: (a task on a cluster's worker, whose environment names the scheduler, must not submit
#: tasks of its own).
IN_PROCESS = object()


def scheduler_address(scheduler: str | None = None) -> str | None:
    """The scheduler to use: ``scheduler``, else Dask's ``scheduler-address`` setting
    (``DASK_SCHEDULER_ADDRESS``), read without importing Dask where it is not set."""
    if scheduler:
        return scheduler
    if os.environ.get("DASK_SCHEDULER_ADDRESS"):
        return os.environ["DASK_SCHEDULER_ADDRESS"]
    try:
        import dask.config
    except ImportError:
        return None
    return dask.config.get("scheduler-address", None)


@contextlib.contextmanager
def cluster_client(*, workers: int | None = None, scheduler: str | None = None, client=None,
                   threads_per_worker: int = 1):
    """The Dask client of a job (see the module docstring); None: run in this process."""
    if client is IN_PROCESS:
        yield None
        return
    if client is not None:
        yield client
        return
    address = scheduler_address(scheduler)
    if workers is not None:
        workers = count("--workers", workers, 1, "how many worker processes, >= 1")
    if address is None and workers is None:
        yield None
        return
    distributed = require("distributed", "dask")
    if address is not None:
        try:
            # the wait is Dask's own setting, distributed.comm.timeouts.connect
            own = distributed.Client(address, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {address}: no Dask scheduler answered "
                              f"({type(exc).__name__}); start one (dask scheduler) or give "
                              "its tcp://HOST:PORT") from None
        try:
            log.info("Dask scheduler %s, dashboard %s", address, own.dashboard_link)
            yield own
        finally:
            own.close()
        return
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=threads_per_worker,
                                       processes=True, dashboard_address=":0",
                                       silence_logs=logging.ERROR)
    own = distributed.Client(cluster, set_as_default=False)
    try:
        log.info("local Dask cluster of %d workers, dashboard %s", workers, own.dashboard_link)
        yield own
    finally:
        own.close()
        cluster.close()


def dashboard(client) -> str:
    """The address of the client's dashboard ('' where it has none)."""
    try:
        return client.dashboard_link or ""
    except (AttributeError, KeyError):
        return ""


def ordered_results(futures):
    """Each future's result in submission order; each is released once yielded."""
    futures = list(futures)
    for i in range(len(futures)):
        fut, futures[i] = futures[i], None
        result = fut.result()
        fut.release()
        yield result
