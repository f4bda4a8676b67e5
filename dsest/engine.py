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
  :func:`check_engine` makes sure the address is one before any work: within
  :data:`PROBE_TIMEOUT_S` the name must resolve, the port accept and the peer greet
  with dask's handshake (:func:`probe_scheduler`); anything else (nothing listening,
  another protocol, an HTTP server, silence) is a :class:`ConfigError` naming it.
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
import importlib
import math
import multiprocessing
import os
import re
import select
import shutil
import signal
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar, cast

from dsest.errors import ConfigError
from dsest.parallel import ordered_map
from dsest.temporaries import pid_alive

__all__ = [
    "CLUSTER_EXTRA",
    "MAX_HANDSHAKE_BYTES",
    "MAX_RUN_S",
    "PROBE_TIMEOUT_S",
    "SCHEDULERS",
    "SLURM_DEFAULTS",
    "DaskEngine",
    "Engine",
    "EngineSpec",
    "LocalEngine",
    "check_engine",
    "duration_text",
    "open_engine",
    "probe_scheduler",
    "require_cluster",
    "run_time_problem",
    "slurm_cluster",
    "slurm_cluster_options",
]

T = TypeVar("T")
R = TypeVar("R")

SCHEDULERS = ("local", "dask://HOST:PORT", "slurm")
CLUSTER_EXTRA = "pip install 'dsest[cluster]'"
#: SLURM defaults: one job of one core and 4 GB for an hour, in the site's default partition.
SLURM_DEFAULTS: dict[str, Any] = {
    "workers": 1,
    "cores_per_worker": 1,
    "memory": "4GB",
    "walltime": "01:00:00",
    "queue": None,
}
_SLURM_ONLY = tuple(SLURM_DEFAULTS)
_DASK = re.compile(r"^dask://(?P<host>[^:/\s]+|\[[0-9a-fA-F:]+\]):(?P<port>\d{1,5})/?$")
_WALLTIME = re.compile(r"^(\d+-)?\d+(:\d{1,2}){0,2}$")
_MEMORY = re.compile(r"^\d+(\.\d+)?\s*([kKMGTP]i?B?|B)?$")
_CONNECT_TIMEOUT_S = 10
#: Longest the check of a ``dask://`` address takes (name lookup, connection and the
#: scheduler's handshake, together), s: a scheduler greets a new connection at once.
PROBE_TIMEOUT_S = 5.0
#: Largest greeting a dask scheduler sends (its handshake is about 60 bytes): a longer
#: frame is another protocol.
MAX_HANDSHAKE_BYTES = 1 << 16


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
            raise ConfigError(
                f"must be local, dask://HOST:PORT or slurm, got {self.scheduler!r}", key="scheduler"
            )
        if self.jobs < 1:
            raise ConfigError(f"must be >= 1, got {self.jobs}", key="jobs")
        if self.jobs > 1 and self.kind != "local":
            raise ConfigError(
                f"applies to the local scheduler only (with {self.scheduler} "
                "the scheduler's workers run the tasks)",
                key="jobs",
            )
        if self.kind != "slurm":
            for key in _SLURM_ONLY:
                if getattr(self, key) is not None:
                    raise ConfigError(
                        f"applies to the slurm scheduler only (this run's is {self.scheduler})",
                        key=key,
                    )
            return
        for key in ("workers", "cores_per_worker"):
            value = getattr(self, key)
            if value is not None and value < 1:
                raise ConfigError(f"must be >= 1, got {value}", key=key)
        if self.memory is not None and not _MEMORY.match(self.memory.strip()):
            raise ConfigError(
                f"must be an amount such as 4GB or 500MB, got {self.memory!r}", key="memory"
            )
        if self.walltime is not None and not _WALLTIME.match(self.walltime.strip()):
            raise ConfigError(
                f"must be SLURM's HH:MM:SS, D-HH:MM:SS or minutes, got {self.walltime!r}",
                key="walltime",
            )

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

    @property
    def parallelism(self) -> int | None:
        """How many tasks run at once: ``jobs`` (local), SLURM jobs x cores per job (slurm);
        None for a dask scheduler (its workers can come and go)."""
        if self.kind == "local":
            return self.jobs
        if self.kind == "slurm":
            return int(self.slurm("workers")) * int(self.slurm("cores_per_worker"))
        return None


#: Longest projected run a sweep or a plan starts, s (30 days on the engine's workers): a
#: longer one is refused before any work, saying what would fit.
MAX_RUN_S = 30 * 86400.0


def duration_text(seconds: float) -> str:
    """``seconds`` for a message: ``40 s``, ``12 min``, ``5.2 h``, ``3.1 days``, ``3.17e+04
    years`` (a unit once there are two of it)."""
    if not math.isfinite(seconds):
        return "forever"
    for unit, size in (("years", 365 * 86400.0), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def run_time_problem(serial_s: float, parallel_s: float, spec: EngineSpec, what: str) -> str | None:
    """Why a run of ``what`` projected at ``serial_s`` seconds in this process plus
    ``parallel_s`` seconds of tasks (one worker's time) is too long for
    :data:`MAX_RUN_S` on ``spec``'s workers, or None (a dask scheduler's workers are not
    known: only ``serial_s`` counts there)."""
    workers = spec.parallelism
    total = serial_s + (parallel_s / workers if workers else 0.0)
    if math.isfinite(total) and total <= MAX_RUN_S:
        return None
    where = f"on {workers} worker{'s' if workers != 1 else ''}" if workers else "in this process"
    return (
        f"{what} would take about {duration_text(total)} {where}, more than the "
        f"{duration_text(MAX_RUN_S)} a run may take"
    )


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
        self.description = "local, inline" if jobs == 1 else f"local, {jobs} worker processes"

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
        return ProcessPoolExecutor(
            jobs, mp_context=context, initializer=_worker_start, initargs=(os.getpid(),)
        )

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
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigError(
            f"{spec.scheduler} needs {module} (the cluster extra): "
            f"{CLUSTER_EXTRA}; --scheduler local needs nothing more",
            key="scheduler",
        ) from None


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
        "cores": cores,
        "processes": cores,
        "memory": str(spec.slurm("memory")).strip(),
        "walltime": str(spec.slurm("walltime")).strip(),
        "job_name": "dsest",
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


def _not_a_scheduler(spec: EngineSpec, why: str) -> ConfigError:
    return ConfigError(
        f"{spec.scheduler} is not a dask scheduler: {why}; give the port "
        "'dask scheduler' listens on (8786 by default; 8787 is its dashboard)",
        key="scheduler",
    )


def _resolve(host: str, port: int, timeout_s: float) -> list[tuple[Any, ...]]:
    """``socket.getaddrinfo`` of ``host`` within ``timeout_s`` (a lookup that hangs is left
    to finish in its own thread); raises ``TimeoutError`` or ``socket.gaierror``."""
    found: list[Any] = []

    def lookup() -> None:
        try:
            found.append(socket.getaddrinfo(host, port, type=socket.SOCK_STREAM))
        except OSError as exc:  # gaierror included
            found.append(exc)

    thread = threading.Thread(target=lookup, name="dask-lookup", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if not found:
        raise TimeoutError
    if isinstance(found[0], OSError):
        raise found[0]
    return list(found[0])


def _receive(sock: socket.socket, size: int, deadline: float) -> bytes:
    """Exactly ``size`` bytes from ``sock`` before ``deadline`` (``time.monotonic``), or
    fewer if the peer closes; ``TimeoutError`` when the deadline passes."""
    data = bytearray()
    while len(data) < size:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(size - len(data))
        if not chunk:
            break
        data += chunk
    return bytes(data)


def _is_handshake(payload: bytes) -> bool:
    """Whether ``payload`` (one frame group of dask's TCP protocol) is a dask handshake: a
    message with the ``python`` and ``pickle-protocol`` a scheduler announces."""
    try:
        # distributed: an optional extra (cluster), present when a dask scheduler is probed.
        from distributed.protocol.core import loads
        from distributed.protocol.utils import unpack_frames

        frames, _ = unpack_frames(payload, partial=True)
        message = cast(Callable[..., object], loads)(frames, deserialize=False)  # untyped
    except Exception:  # whatever does not decode is not dask's protocol
        return False
    return isinstance(message, dict) and "python" in message and "pickle-protocol" in message


def probe_scheduler(spec: EngineSpec, timeout_s: float | None = None) -> None:
    """Raise :class:`ConfigError` (key ``scheduler``, naming the address) unless a dask
    scheduler answers at ``spec``'s ``dask://`` address within ``timeout_s`` seconds
    (None: :data:`PROBE_TIMEOUT_S`).

    A dask scheduler greets every new connection with its handshake (8 bytes of length,
    then a small msgpack message), so the check needs no request: a name that does not
    resolve, a port nothing listens on, a peer that closes, sends nothing (an HTTP
    server waits for a request) or sends anything else are refused, in at most
    ``timeout_s`` in all, and nothing larger than :data:`MAX_HANDSHAKE_BYTES` is read.
    The greeting is sent back (a valid handshake), so the scheduler logs nothing.
    """
    m = _DASK.match(spec.scheduler)
    if m is None:
        raise ValueError(f"{spec.scheduler!r} is not a dask:// scheduler")
    host, port = m["host"].strip("[]"), int(m["port"])
    timeout_s = PROBE_TIMEOUT_S if timeout_s is None else timeout_s
    deadline = time.monotonic() + timeout_s
    try:
        addresses = _resolve(host, port, timeout_s)
    except TimeoutError:
        raise ConfigError(
            f"cannot reach the dask scheduler at {spec.scheduler}: looking up "
            f"{host!r} took more than {timeout_s:g} s",
            key="scheduler",
        ) from None
    except OSError as exc:
        raise ConfigError(
            f"cannot reach the dask scheduler at {spec.scheduler}: unknown host "
            f"{host!r} ({exc.strerror or exc})",
            key="scheduler",
        ) from None
    problem = "no address to connect to"
    for family, kind, proto, _, where in addresses:
        left = deadline - time.monotonic()
        if left <= 0:
            problem = f"no connection within {timeout_s:g} s"
            break
        sock = socket.socket(family, kind, proto)
        try:
            sock.settimeout(left)
            try:
                sock.connect(where)
            except TimeoutError:
                problem = f"no connection within {timeout_s:g} s"
                continue
            except OSError as exc:
                problem = (
                    "nothing listens on that port (connection refused)"
                    if isinstance(exc, ConnectionRefusedError)
                    else exc.strerror or str(exc)
                )
                continue
            try:
                head = _receive(sock, 8, deadline)
                if len(head) < 8:
                    raise _not_a_scheduler(
                        spec, "it closed the connection without dask's handshake"
                    )
                (size,) = struct.unpack("Q", head)  # dask's frame length, native order
                if not 0 < size <= MAX_HANDSHAKE_BYTES:
                    raise _not_a_scheduler(spec, "it answers in another protocol")
                payload = _receive(sock, size, deadline)
            except TimeoutError:
                raise _not_a_scheduler(
                    spec,
                    f"it sent nothing within {timeout_s:g} s (a dask scheduler greets at once)",
                ) from None
            except OSError as exc:
                raise _not_a_scheduler(
                    spec, f"the connection failed ({exc.strerror or exc})"
                ) from None
            if len(payload) < size or not _is_handshake(payload):
                raise _not_a_scheduler(spec, "it answers in another protocol")
            with contextlib.suppress(OSError):
                sock.settimeout(max(0.1, deadline - time.monotonic()))
                sock.sendall(head + payload)
            return
        finally:
            sock.close()
    raise ConfigError(
        f"cannot reach the dask scheduler at {spec.scheduler}: {problem}", key="scheduler"
    )


def check_engine(spec: EngineSpec) -> None:
    """Raise :class:`ConfigError` (key ``scheduler``) now if ``spec``'s engine cannot start
    here: the cluster extra is missing, a ``dask://`` address is not a dask scheduler
    that answers (:func:`probe_scheduler`, within :data:`PROBE_TIMEOUT_S`), or SLURM's
    ``sbatch`` is not on the PATH. Nothing is created: call it before the outputs."""
    if spec.kind == "local":
        return
    require_cluster(spec, "distributed")
    if spec.kind == "dask":
        probe_scheduler(spec)
    if spec.kind == "slurm":
        require_cluster(spec, "dask_jobqueue")
        if shutil.which("sbatch") is None:
            raise ConfigError(
                "SLURM's sbatch is not on the PATH: run on a SLURM login node, "
                "or use --scheduler local",
                key="scheduler",
            )


def open_engine(spec: EngineSpec) -> Engine:
    """The engine ``spec`` describes, ready to :meth:`~Engine.map` (use as a context manager).

    Raises :class:`ConfigError` (key ``scheduler``) when the cluster extra is missing,
    the dask scheduler cannot be reached or is not one (:func:`check_engine`), or
    SLURM's ``sbatch`` is not on the PATH.
    """
    if spec.kind == "local":
        return LocalEngine(spec.jobs)
    check_engine(spec)
    distributed = require_cluster(spec, "distributed")
    if spec.kind == "dask":
        try:
            client = distributed.Client(spec.address, timeout=_CONNECT_TIMEOUT_S)
        except Exception as exc:  # it answered the probe, then failed: say so
            text = str(exc).splitlines()[0] if str(exc) else "the connection failed"
            raise ConfigError(
                f"cannot reach the dask scheduler at {spec.scheduler}: {text}", key="scheduler"
            ) from None
        workers = len(client.scheduler_info().get("workers", {}))
        return DaskEngine(
            client, description=f"dask scheduler {spec.address}, {workers} workers now"
        )
    cluster = slurm_cluster(spec)
    try:
        cluster.scale(jobs=int(spec.slurm("workers")))
        client = distributed.Client(cluster)
    except BaseException:
        cluster.close()
        raise
    return DaskEngine(
        client,
        cluster,
        description=(
            f"slurm, {spec.slurm('workers')} jobs x {spec.slurm('cores_per_worker')} cores "
            f"(they start when SLURM schedules them)"
        ),
    )
