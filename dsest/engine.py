"""Where the tasks of a batch run: processes on this machine, an existing
``dask.distributed`` scheduler, or SLURM jobs through ``dask-jobqueue``.

Every engine has one operation, :meth:`Engine.map`: ``fn(item)`` for each item,
results in input order. The task function and its items are the same whatever the
engine (they are pickled to the workers), so the results are too, bit for bit;
only where the work runs changes. A task should be coarse (one input file, or a group
of trials of a big one), not a sample: an engine costs milliseconds per task.

* ``local`` (the default): ``jobs`` worker processes on this machine (``jobs = 1``
  runs inline, with no worker); needs nothing beyond dsest itself.
* ``dask://HOST:PORT``: the workers of a running ``dask.distributed`` scheduler
  (``dask scheduler`` plus ``dask worker`` processes, or a cluster a site runs).
  The workers must import the same dsest and see the files at the same paths.
* ``slurm``: a ``dask_jobqueue.SLURMCluster`` started here (its scheduler runs in
  this process), which submits ``workers`` SLURM jobs; each job has
  ``cores_per_worker`` cores and ``memory`` and runs one single-threaded dask worker
  per core, for at most ``walltime``, in partition ``queue``.

``dask``/``distributed``/``dask-jobqueue`` are the optional ``cluster`` extra
(``pip install 'dsest[cluster]'``); without them ``local`` works and the others
raise :class:`ConfigError` saying what to install.
"""

from __future__ import annotations

import abc
import contextlib
import multiprocessing
import os
import re
import select
import shutil
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

from dsest.errors import ConfigError
from dsest.parallel import ordered_map
from dsest.publish import pid_alive

T = TypeVar("T")
R = TypeVar("R")

SCHEDULERS = ("local", "dask://HOST:PORT", "slurm")
CLUSTER_EXTRA = "pip install 'dsest[cluster]'"
#: SLURM defaults: one job of one core and 4 GB for an hour, in the site's default partition.
SLURM_DEFAULTS: dict[str, Any] = {"workers": 1, "cores_per_worker": 1, "memory": "4GB",
                                  "walltime": "01:00:00", "queue": None}
_SLURM_ONLY = tuple(SLURM_DEFAULTS)
_DASK = re.compile(r"^dask://(?P<host>[^:/\s]+|\[[0-9a-fA-F:]+\]):(?P<port>\d{1,5})/?$")
_WALLTIME = re.compile(r"^(\d+-)?\d+(:\d{1,2}){0,2}$")
_MEMORY = re.compile(r"^\d+(\.\d+)?\s*([kKMGTP]i?B?|B)?$")
_CONNECT_TIMEOUT_S = 10


@dataclass(frozen=True)
class EngineSpec:
    """Which engine runs a batch and how big it is (parameters named as the CLI's options).

    ``scheduler``: ``local``, ``dask://HOST:PORT`` or ``slurm``. ``jobs``: worker
    processes of ``local``. For ``slurm`` only (None: :data:`SLURM_DEFAULTS`):
    ``workers`` (SLURM jobs), ``cores_per_worker``, ``memory`` per job (``4GB``,
    ``500MB``, ``16GiB``), ``walltime`` (SLURM's ``HH:MM:SS``, ``D-HH:MM:SS``, or
    minutes), ``queue`` (the SLURM partition; None: the site's default).
    """

    scheduler: str = "local"
    jobs: int = 1
    workers: int | None = None
    cores_per_worker: int | None = None
    memory: str | None = None
    walltime: str | None = None
    queue: str | None = None

    def __post_init__(self) -> None:
        if self.kind == "unknown":
            raise ConfigError(f"must be local, dask://HOST:PORT or slurm, got {self.scheduler!r}",
                              key="scheduler")
        if self.jobs < 1:
            raise ConfigError(f"must be >= 1, got {self.jobs}", key="jobs")
        if self.jobs > 1 and self.kind != "local":
            raise ConfigError(f"applies to the local scheduler only (with {self.scheduler} "
                              "the scheduler's workers run the tasks)", key="jobs")
        if self.kind != "slurm":
            for key in _SLURM_ONLY:
                if getattr(self, key) is not None:
                    raise ConfigError(f"applies to the slurm scheduler only (this run's is "
                                      f"{self.scheduler})", key=key)
            return
        for key in ("workers", "cores_per_worker"):
            value = getattr(self, key)
            if value is not None and value < 1:
                raise ConfigError(f"must be >= 1, got {value}", key=key)
        if self.memory is not None and not _MEMORY.match(self.memory.strip()):
            raise ConfigError(f"must be an amount such as 4GB or 500MB, got {self.memory!r}",
                              key="memory")
        if self.walltime is not None and not _WALLTIME.match(self.walltime.strip()):
            raise ConfigError(f"must be SLURM's HH:MM:SS, D-HH:MM:SS or minutes, got "
                              f"{self.walltime!r}", key="walltime")

    @property
    def kind(self) -> str:
        """``local``, ``dask`` or ``slurm`` (``unknown`` for anything else)."""
        if self.scheduler in ("local", "slurm"):
            return self.scheduler
        return "dask" if _DASK.match(self.scheduler) else "unknown"

    @property
    def address(self) -> str:
        """The dask scheduler's address (``tcp://HOST:PORT``), for ``dask://`` only."""
        m = _DASK.match(self.scheduler)
        if m is None:
            raise ValueError(f"{self.scheduler!r} is not a dask:// scheduler")
        return f"tcp://{m['host']}:{m['port']}"

    def slurm(self, key: str) -> Any:
        """A SLURM option: the value given, else its default."""
        value = getattr(self, key)
        return SLURM_DEFAULTS[key] if value is None else value


class Engine(abc.ABC):
    """Runs tasks; use as a context manager (it releases its workers at the end)."""

    description = "engine"

    @abc.abstractmethod
    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        """``fn(item)`` for every item, in input order. An exception from ``fn`` is raised
        at that item's place; stopping early cancels the items not yet run."""

    def close(self) -> None:  # noqa: B027 - an engine without workers has nothing to release
        """Release the workers."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LocalEngine(Engine):
    """``jobs`` worker processes on this machine (inline for one job)."""

    def __init__(self, jobs: int = 1) -> None:
        self.jobs = jobs
        self.description = ("local, inline" if jobs == 1
                            else f"local, {jobs} worker processes")

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        if self.jobs == 1:
            return ordered_map(fn, items, 1)
        return ordered_map(fn, items, self.jobs, executor=_process_pool(fn.__module__))


def _process_pool(preload: str) -> Callable[[int], Executor]:
    """A maker of process pools for ``ordered_map``: ``forkserver`` children (forking this
    process would copy pyarrow's and the hash's threads mid-flight), with the task's
    module imported once in the server, not in every child."""
    def make(jobs: int) -> Executor:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([preload])
        return ProcessPoolExecutor(jobs, mp_context=context, initializer=_worker_start,
                                   initargs=(os.getpid(),))
    return make


def _worker_start(parent: int) -> None:
    """In each local worker: leave Ctrl-C to the parent (which stops the batch), and die
    with the parent: a SIGKILLed ``dsest`` must not leave workers writing results.

    The worker's own parent is the fork server, which outlives ``dsest`` while workers
    live (so PR_SET_PDEATHSIG would not fire): a thread waits on a pidfd of ``dsest``
    itself (immune to PID reuse) and ends the worker when it exits.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        fd = os.pidfd_open(parent)
    except (AttributeError, OSError):  # not Linux >= 5.3, or the parent is already gone
        if not pid_alive(parent):
            os._exit(1)
        return

    def watch() -> None:
        select.select([fd], [], [])
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


class DaskEngine(Engine):
    """The workers of a ``dask.distributed`` client (of a scheduler, or of a cluster
    object this engine owns and closes)."""

    def __init__(self, client: Any, cluster: Any = None, description: str = "dask") -> None:
        self.client = client
        self.cluster = cluster
        self.description = description

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        # Every task is handed to the scheduler at once (it balances them across the
        # workers); results come back in input order. pure=False: a rerun is a new task.
        futures = self.client.map(fn, list(items), pure=False) if items else []
        try:
            for future in futures:
                yield future.result()
        finally:
            with contextlib.suppress(Exception):
                self.client.cancel(futures)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def require_cluster(spec: EngineSpec, module: str = "distributed") -> Any:
    """Import an optional module of the ``cluster`` extra, or say what to install."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigError(f"{spec.scheduler} needs {module} (the cluster extra): "
                          f"{CLUSTER_EXTRA}; --scheduler local needs nothing more",
                          key="scheduler") from None


def slurm_cluster_options(spec: EngineSpec) -> dict[str, Any]:
    """The keyword arguments of ``dask_jobqueue.SLURMCluster`` for ``spec``.

    One SLURM job per worker, with ``cores_per_worker`` cores (``--cpus-per-task``)
    and ``memory`` (``--mem``), running as many single-threaded dask worker
    processes (the fits hold the GIL part of the time, so threads would not scale),
    with this Python (``sys.executable``: the workers must see the same
    installation, on the shared filesystem).
    """
    cores = int(spec.slurm("cores_per_worker"))
    options: dict[str, Any] = {
        "cores": cores, "processes": cores, "memory": str(spec.slurm("memory")).strip(),
        "walltime": str(spec.slurm("walltime")).strip(), "job_name": "dsest",
        "python": sys.executable,
    }
    if spec.queue is not None:
        options["queue"] = spec.queue
    return options


def slurm_cluster(spec: EngineSpec) -> Any:
    """A ``dask_jobqueue.SLURMCluster`` for ``spec`` (its scheduler starts here; no job is
    submitted until it is scaled). ``.job_script()`` is what each job runs."""
    require_cluster(spec, "distributed")
    jobqueue = require_cluster(spec, "dask_jobqueue")
    return jobqueue.SLURMCluster(**slurm_cluster_options(spec))


def check_engine(spec: EngineSpec) -> None:
    """Raise :class:`ConfigError` (key ``scheduler``) now if ``spec``'s engine cannot start
    here: the cluster extra is missing, or SLURM's ``sbatch`` is not on the PATH."""
    if spec.kind == "local":
        return
    require_cluster(spec, "distributed")
    if spec.kind == "slurm":
        require_cluster(spec, "dask_jobqueue")
        if shutil.which("sbatch") is None:
            raise ConfigError("SLURM's sbatch is not on the PATH: run on a SLURM login node, "
                              "or use --scheduler local", key="scheduler")


def open_engine(spec: EngineSpec) -> Engine:
    """The engine ``spec`` describes, ready to :meth:`~Engine.map` (use as a context manager).

    Raises :class:`ConfigError` (key ``scheduler``) when the cluster extra is missing,
    the dask scheduler cannot be reached, or SLURM's ``sbatch`` is not on the PATH.
    """
    if spec.kind == "local":
        return LocalEngine(spec.jobs)
    check_engine(spec)
    distributed = require_cluster(spec, "distributed")
    if spec.kind == "dask":
        try:
            client = distributed.Client(spec.address, timeout=_CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the dask scheduler at {spec.address}: "
                              f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}",
                              key="scheduler") from None
        workers = len(client.scheduler_info().get("workers", {}))
        return DaskEngine(client, description=f"dask scheduler {spec.address}, "
                                              f"{workers} workers now")
    cluster = slurm_cluster(spec)
    try:
        cluster.scale(jobs=int(spec.slurm("workers")))
        client = distributed.Client(cluster)
    except BaseException:
        cluster.close()
        raise
    return DaskEngine(client, cluster, description=(
        f"slurm, {spec.slurm('workers')} jobs x {spec.slurm('cores_per_worker')} cores "
        f"(they start when SLURM schedules them)"))

