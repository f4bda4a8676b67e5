"""``synth_file(..., logs_dir=…)`` (``dsest ingest synth --emit-logs DIR``): the logs folder
is a folder output like a report's: staged, published with its manifest, a user's files
kept, a user's file where a log would go refused before the simulation, and a failure
leaves nothing behind."""

from __future__ import annotations

from pathlib import Path

import pytest

from dsest.errors import ConfigError
from dsest.ingest.synth import config as synth_config
from dsest.ingest.synth.preset import hman
from dsest.jobs import synth as synth_job
from dsest.jobs.context import JobContext
from dsest.manifest import NAME as MANIFEST


def _config():
    return synth_config.validate(
        synth_config.merge(
            hman(),
            {
                "duration_s": 4.0,
                "seed": 1,
                "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": [0.0], "repeats": 2},
            },
        )
    )


def _tree(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


def test_the_logs_are_published_with_a_manifest_and_a_rerun_keeps_the_users_files(tmp_path):
    logs = tmp_path / "logs"
    synth_job.synth_file(_config(), tmp_path / "t.parquet", JobContext("test"), logs_dir=logs)
    assert (logs / MANIFEST).is_file() and (logs / "manifest.csv").is_file()
    (logs / "notes.txt").write_text("mine")
    (logs / "subject=S01").mkdir()
    (logs / "subject=S01" / "trials.parquet").write_text("my data")
    synth_job.synth_file(_config(), tmp_path / "t.parquet", JobContext("test"), logs_dir=logs)
    assert (logs / "notes.txt").read_text() == "mine"
    assert (logs / "subject=S01" / "trials.parquet").read_text() == "my data"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no lock, staging


def test_a_users_file_where_a_log_would_go_is_refused_before_the_simulation(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "manifest.csv").write_text("my own manifest")
    before = _tree(tmp_path)
    with pytest.raises(ConfigError, match="manifest.csv"):
        synth_job.synth_file(_config(), tmp_path / "t.parquet", JobContext("test"), logs_dir=logs)
    assert _tree(tmp_path) == before
    assert (logs / "manifest.csv").read_text() == "my own manifest"


def test_a_failure_while_emitting_leaves_no_logs_and_no_trials(tmp_path, monkeypatch):
    from dsest.ingest import emit

    real = emit._write_csv
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(*args, **kwargs)

    monkeypatch.setattr(emit, "_write_csv", failing)
    with pytest.raises(OSError):
        synth_job.synth_file(
            _config(),
            tmp_path / "t.parquet",
            JobContext("test"),
            logs_dir=tmp_path / "logs",
        )
    assert _tree(tmp_path) == []  # on the old code the first trial's logs stayed
