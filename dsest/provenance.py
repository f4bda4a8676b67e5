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
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import dsest

__all__ = [
    "METADATA_KEY",
    "SCHEMA_VERSION",
    "build",
    "decode",
    "encode",
    "extend",
    "input_record",
    "sha256_file",
    "step",
]

METADATA_KEY = b"dsest"
SCHEMA_VERSION = 1


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, as a hex string; of a folder (a rosbag2 bag), of its
    files' relative paths and SHA-256s in path order."""
    digest = hashlib.sha256()
    if Path(path).is_dir():
        root = Path(path)
        for p in sorted(q for q in root.rglob("*") if q.is_file()):
            digest.update(f"{p.relative_to(root).as_posix()}\0{sha256_file(p)}\n".encode())
        return digest.hexdigest()
    buffer = bytearray(chunk)
    view = memoryview(buffer)
    with open(path, "rb", buffering=0) as fh:
        while n := fh.readinto(buffer):
            digest.update(view[:n])
    return digest.hexdigest()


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


def extend(
    previous: Mapping[str, Any] | None, schema: str, new_step: Mapping[str, Any]
) -> dict[str, Any]:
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
