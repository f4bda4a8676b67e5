"""Provenance carried in every dsest file's key-value metadata under the key ``dsest``.

The value is JSON::

    {"schema": "trials" | "results", "schema_version": 1, "dsest_version": "0.1.0",
     "steps": [{"step": "ingest synth", "command": "dsest ingest synth ...",
                "config": {...}, "inputs": [{"path": ..., "sha256": ...}],
                "created_utc": "..."}, ...]}

Each command appends its own step to the steps of its input, so a results file
tells how its trials were made as well as how they were estimated.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import dsest

METADATA_KEY = b"dsest"
SCHEMA_VERSION = 1


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, as a hex string."""
    digest = hashlib.sha256()
    buffer = bytearray(chunk)
    view = memoryview(buffer)
    with open(path, "rb", buffering=0) as fh:
        while n := fh.readinto(buffer):
            digest.update(view[:n])
    return digest.hexdigest()


class _PendingDigest:
    """SHA-256 of a file computed in a daemon thread (hashlib and reads release the GIL)."""

    def __init__(self, path: Path) -> None:
        self._value: str | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(path,), daemon=True)
        self._thread.start()

    def _run(self, path: Path) -> None:
        try:
            self._value = sha256_file(path)
        except BaseException as exc:  # noqa: BLE001 - re-raised in result()
            self._error = exc

    def result(self) -> str:
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._value is not None
        return self._value


_PENDING: dict[tuple, _PendingDigest] = {}
_PENDING_LOCK = threading.Lock()


def start_sha256(path: str | Path) -> Callable[[], str]:
    """Start computing a file's SHA-256 in the background; returns a function that waits
    for the hex digest.

    Calls for the same unchanged file (same inode, size and modification time) share
    one computation, so a command can start hashing its input before its heavy
    imports and the reader that opens the file later picks up the same digest.
    """
    st = os.stat(path)
    key = (os.path.realpath(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    with _PENDING_LOCK:
        pending = _PENDING.get(key)
        if pending is None:
            pending = _PENDING[key] = _PendingDigest(Path(path))
    return pending.result


def input_record(path: str | Path, sha256: str | None = None) -> dict[str, str]:
    """One entry of a step's ``inputs``: the path as given and its SHA-256."""
    return {"path": str(path), "sha256": sha256 if sha256 is not None else sha256_file(path)}


def step(
    name: str,
    command: str,
    config: Mapping[str, Any],
    inputs: Sequence[Mapping[str, str]] = (),
) -> dict[str, Any]:
    """A provenance step: what ran, with which resolved configuration, on which inputs."""
    return {
        "step": name,
        "command": command,
        "config": dict(config),
        "inputs": [dict(i) for i in inputs],
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def build(schema: str, steps: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The provenance document of a file of kind ``schema`` ("trials" or "results")."""
    return {
        "schema": schema,
        "schema_version": SCHEMA_VERSION,
        "dsest_version": dsest.__version__,
        "steps": [dict(s) for s in steps],
    }


def extend(previous: Mapping[str, Any] | None, schema: str, new_step: Mapping[str, Any]):
    """Provenance of a file derived from one with provenance ``previous`` by ``new_step``."""
    steps = list(previous.get("steps", [])) if previous else []
    return build(schema, [*steps, new_step])


def encode(provenance: Mapping[str, Any]) -> dict[bytes, bytes]:
    """Key-value metadata holding ``provenance``."""
    return {METADATA_KEY: json.dumps(provenance, sort_keys=True).encode()}


def decode(metadata: Mapping[bytes, bytes] | None) -> dict[str, Any] | None:
    """The provenance in key-value ``metadata``, or None when there is none or it is not JSON."""
    if not metadata or METADATA_KEY not in metadata:
        return None
    try:
        value = json.loads(metadata[METADATA_KEY])
    except (ValueError, UnicodeDecodeError):
        return None
    return value if isinstance(value, dict) else None
