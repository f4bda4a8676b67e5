"""dsest.engine: one map over local processes, a dask.distributed scheduler or SLURM."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from distributed import Client, LocalCluster

from dsest import engine
from dsest.engine import EngineSpec
from dsest.errors import ConfigError
from tests.fakeservers import closed_port, fake_server


def square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("three")
    return x


@pytest.mark.parametrize(
    "scheduler, kind",
    [
        ("local", "local"),
        ("slurm", "slurm"),
        ("dask://192.0.2.5:8786", "dask"),
        ("dask://scheduler.example.org:8786/", "dask"),
        ("dask://[::1]:8786", "dask"),
    ],
)
def test_scheduler_kinds(scheduler, kind):
    assert EngineSpec(scheduler=scheduler).kind == kind


def test_dask_address():
    assert EngineSpec(scheduler="dask://scheduler.example.org:8786").address == (
        "tcp://scheduler.example.org:8786"
    )


@pytest.mark.parametrize(
    "kwargs, key, problem",
    [
        ({"scheduler": "dask"}, "scheduler", "must be local, dask://HOST:PORT or slurm"),
        ({"scheduler": "tcp://h:1"}, "scheduler", "must be local"),
        ({"scheduler": "dask://h"}, "scheduler", "must be local"),
        ({"jobs": 0}, "jobs", ">= 1"),
        ({"scheduler": "dask://h:1", "jobs": 2}, "jobs", "local scheduler only"),
        ({"workers": 2}, "workers", "slurm scheduler only"),
        ({"scheduler": "dask://h:1", "queue": "gpu"}, "queue", "slurm scheduler only"),
        ({"scheduler": "slurm", "workers": 0}, "workers", ">= 1"),
        ({"scheduler": "slurm", "memory": "lots"}, "memory", "4GB"),
        ({"scheduler": "slurm", "walltime": "2h"}, "walltime", "HH:MM:SS"),
    ],
)
def test_bad_specs_name_the_parameter(kwargs, key, problem):
    with pytest.raises(ConfigError, match=problem) as err:
        EngineSpec(**kwargs)
    assert err.value.key == key


def test_local_inline_and_processes_give_the_same_in_order():
    items = list(range(12))
    with engine.open_engine(EngineSpec()) as inline:
        one = list(inline.map(square_and_pid, items))
    with engine.open_engine(EngineSpec(jobs=2)) as pool:
        two = list(pool.map(square_and_pid, items))
    assert [r for r, _ in one] == [r for r, _ in two] == [x * x for x in items]
    assert {p for _, p in one} == {os.getpid()}
    assert os.getpid() not in {p for _, p in two} and len({p for _, p in two}) <= 2


@pytest.mark.parametrize("jobs", [1, 2])
def test_local_error_at_its_place(jobs):
    got = []
    with engine.open_engine(EngineSpec(jobs=jobs)) as runner, pytest.raises(ValueError):
        for value in runner.map(fail_on_three, list(range(6))):
            got.append(value)
    assert got == [0, 1, 2]


def test_dask_engine_in_order_with_errors():
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        spec = EngineSpec(scheduler=cluster.scheduler_address.replace("tcp://", "dask://"))
        with engine.open_engine(spec) as runner:
            assert "2 workers" in runner.description
            assert [r for r, _ in runner.map(square_and_pid, list(range(20)))] == [
                x * x for x in range(20)
            ]
            got = []
            with pytest.raises(ValueError, match="three"):
                for value in runner.map(fail_on_three, list(range(6))):
                    got.append(value)
            assert got == [0, 1, 2]
            assert list(runner.map(square_and_pid, [])) == []


def test_unreachable_dask_scheduler_is_a_config_error(monkeypatch):
    monkeypatch.setattr(engine, "_CONNECT_TIMEOUT_S", 0.5)
    with pytest.raises(ConfigError, match="cannot reach the dask scheduler") as err:
        engine.open_engine(EngineSpec(scheduler="dask://127.0.0.1:9"))
    assert err.value.key == "scheduler"


@pytest.mark.parametrize(
    "scheduler, missing",
    [
        ("dask://127.0.0.1:8786", "distributed"),
        ("slurm", "distributed"),
        ("slurm", "dask_jobqueue"),
    ],
)
def test_without_the_cluster_extra(monkeypatch, scheduler, missing):
    # A module set to None in sys.modules cannot be imported: as if not installed.
    monkeypatch.setitem(sys.modules, missing, None)
    monkeypatch.setattr(engine.shutil, "which", lambda name: "/usr/bin/sbatch")
    with pytest.raises(ConfigError, match=r"pip install 'dsest\[cluster\]'") as err:
        engine.open_engine(EngineSpec(scheduler=scheduler))
    assert err.value.key == "scheduler" and missing in err.value.problem
    # ... while the local engine needs none of them
    for name in ("distributed", "dask", "dask_jobqueue"):
        monkeypatch.setitem(sys.modules, name, None)
    with engine.open_engine(EngineSpec(jobs=2)) as runner:
        assert [r for r, _ in runner.map(square_and_pid, [1, 2, 3])] == [1, 4, 9]


def test_slurm_needs_sbatch(monkeypatch):
    monkeypatch.setattr(engine.shutil, "which", lambda name: None)
    with pytest.raises(ConfigError, match="sbatch is not on the PATH") as err:
        engine.open_engine(EngineSpec(scheduler="slurm"))
    assert err.value.key == "scheduler"


def test_slurm_job_script_follows_the_options():
    # No SLURM on this machine (no slurmctld/slurmd): the test stops at the job script
    # dask-jobqueue would hand to sbatch, built by dask-jobqueue itself from our options.
    spec = EngineSpec(
        scheduler="slurm",
        workers=3,
        cores_per_worker=4,
        memory="16GB",
        walltime="02:30:00",
        queue="short",
    )
    cluster = engine.slurm_cluster(spec)
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    lines = script.splitlines()
    assert lines[0].startswith("#!")
    sbatch = {line for line in lines if line.startswith("#SBATCH")}
    assert {
        "#SBATCH -J dsest",
        "#SBATCH -p short",
        "#SBATCH -n 1",
        "#SBATCH --cpus-per-task=4",
        "#SBATCH -t 02:30:00",
    } <= sbatch
    assert any(line.startswith("#SBATCH --mem=") and "15G" in line for line in sbatch)
    (worker,) = [line for line in lines if "distributed.cli.dask_worker" in line]
    assert worker.startswith(sys.executable)  # the same Python (and dsest) as this one
    assert "--nworkers 4" in worker and "--nthreads 1" in worker  # one task per core
    assert "--memory-limit 3.73GiB" in worker  # 16 GB over 4 workers, as dask writes it


def test_slurm_defaults_and_no_queue():
    options = engine.slurm_cluster_options(EngineSpec(scheduler="slurm"))
    assert options == {
        "cores": 1,
        "processes": 1,
        "memory": "4GB",
        "walltime": "01:00:00",
        "job_name": "dsest",
        "python": sys.executable,
    }
    cluster = engine.slurm_cluster(EngineSpec(scheduler="slurm"))
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#SBATCH -p" not in script and "#SBATCH -t 01:00:00" in script


def test_local_workers_die_with_a_killed_parent(tmp_path):
    # A SIGKILLed batch must not leave its workers running (and writing results).
    pids = tmp_path / "pids"
    code = textwrap.dedent(f"""
        import os, time
        from dsest.engine import EngineSpec, open_engine
        from tests.test_engine import sleep_and_record
        if __name__ == "__main__":
            with open_engine(EngineSpec(jobs=2)) as runner:
                list(runner.map(sleep_and_record, [{str(pids)!r}] * 4))
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=os.getcwd())
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (
        pids.exists() and len(pids.read_text().split()) >= 2
    ):
        time.sleep(0.05)
    workers = [int(p) for p in pids.read_text().split()]
    assert len(set(workers)) == 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.05)
    assert not any(_alive(p) for p in workers)


def sleep_and_record(path: str) -> None:
    with open(path, "a") as fh:
        fh.write(f"{os.getpid()}\n")
    time.sleep(30)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead too (its parent has not reaped it yet)
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_dask_client_is_released(monkeypatch):
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        spec = EngineSpec(scheduler=cluster.scheduler_address.replace("tcp://", "dask://"))
        runner = engine.open_engine(spec)
        assert isinstance(runner, engine.DaskEngine) and isinstance(runner.client, Client)
        with runner:
            pass
        assert runner.client.status == "closed"


@pytest.mark.parametrize(
    "kind, why",
    [
        ("garbage", "it answers in another protocol"),
        ("http", "it sent nothing within 1 s"),
        ("silent", "it sent nothing within 1 s"),
        ("closes", "it closed the connection without dask's handshake"),
    ],
)
def test_an_address_that_is_not_a_dask_scheduler_is_refused_in_bounded_time(monkeypatch, kind, why):
    # Before: another protocol gave "MemoryError: Unable to allocate 2.82 EiB", an HTTP
    # server hung until killed (here: until the fake server drops the connection).
    monkeypatch.setattr(engine, "PROBE_TIMEOUT_S", 1.0, raising=False)
    with fake_server(kind, hold_s=4.0) as address:
        spec = EngineSpec(scheduler=address)
        for step in (engine.check_engine, engine.open_engine):  # check_engine: before outputs
            start = time.monotonic()
            with pytest.raises(ConfigError) as err:
                step(spec)
            assert time.monotonic() - start < 2.0, step
            assert err.value.key == "scheduler"
            assert err.value.problem.startswith(f"{address} is not a dask scheduler: {why}")
            assert "8786" in err.value.problem and "\n" not in err.value.problem


def test_a_port_nothing_listens_on_is_refused_at_once():
    address = closed_port()
    start = time.monotonic()
    with pytest.raises(ConfigError) as err:
        engine.check_engine(EngineSpec(scheduler=address))
    assert time.monotonic() - start < 1.0  # before: retried for 10 s
    assert err.value.key == "scheduler"
    assert err.value.problem == (
        f"cannot reach the dask scheduler at {address}: nothing "
        "listens on that port (connection refused)"
    )


def test_a_dask_scheduler_passes_the_check_and_sees_a_whole_handshake(caplog):
    import logging

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        spec = EngineSpec(scheduler=cluster.scheduler_address.replace("tcp://", "dask://"))
        with caplog.at_level(logging.INFO, logger="distributed"):
            start = time.monotonic()
            engine.probe_scheduler(spec)
            assert time.monotonic() - start < 1.0
            time.sleep(0.2)  # the scheduler's side of the closed connection
        with engine.open_engine(spec) as runner:
            assert [r for r, _ in runner.map(square_and_pid, [2, 3])] == [4, 9]
    assert not [r for r in caplog.records if "before handshake" in r.getMessage()]


def test_run_time_limit_and_its_text():
    assert [engine.duration_text(s) for s in (40, 130, 5 * 3600, 3 * 86400, 1e12)] == [
        "40 s",
        "2.17 min",
        "5 h",
        "3 days",
        "3.17e+04 years",
    ]
    assert EngineSpec(jobs=3).parallelism == 3
    assert EngineSpec(scheduler="slurm", workers=4, cores_per_worker=2).parallelism == 8
    assert EngineSpec(scheduler="dask://scheduler.example.org:8786").parallelism is None
    assert engine.run_time_problem(10.0, 29 * 86400.0, EngineSpec(), "it") is None
    assert engine.run_time_problem(0.0, 60 * 86400.0, EngineSpec(), "it") == (
        "it would take about 60 days on 1 worker, more than the 30 days a run may take"
    )
    assert engine.run_time_problem(0.0, 60 * 86400.0, EngineSpec(jobs=2), "it") is None
    # with a dask scheduler only the time spent here counts (its workers are not known)
    dask = EngineSpec(scheduler="dask://scheduler.example.org:8786")
    assert engine.run_time_problem(0.0, 1e12, dask, "it") is None
    assert "in this process" in engine.run_time_problem(31 * 86400.0, 0.0, dask, "it")
