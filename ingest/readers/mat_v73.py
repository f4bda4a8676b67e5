"""MATLAB v7.3 ``.mat`` files (HDF5 containers), read with ``h5py`` (optional extra
``dsest[mat73]``).

``save(name, '-v7.3')`` (MATLAB's choice for variables over 2 GB) writes an HDF5
file behind a 512-byte MATLAB header. Each variable is an HDF5 object whose
``MATLAB_class`` attribute says what it is:

- numeric and ``logical`` arrays: datasets, stored column-major, so the HDF5 shape
  is MATLAB's size reversed (a 400x1 column is a (1, 400) dataset);
- ``char``: a dataset of UTF-16 code units;
- a scalar ``struct``: a group with one member per field;
- a struct *array*: a group whose fields are datasets of object references
  (the struct array's size), one reference per element, into the ``#refs#`` group;
- ``cell``: a dataset of object references into ``#refs#``;
- an empty array: a dataset holding its size, with ``MATLAB_empty = 1``.

:func:`load` turns the requested variables into what ``scipy.io.loadmat(...,
simplify_cells=True)`` gives for a v7 file (dicts for structs, lists of dicts for
struct arrays, squeezed arrays, strings), so the ``.mat`` reader treats both
versions alike: same mapping keys, same layouts (plain arrays, struct fields,
timeseries structs, Simulink scopes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dsest.errors import ConfigError, InputError, excerpt

__all__ = [
    "HDF5_SIGNATURE",
    "HEADER_BYTES",
    "INSTALL_HINT",
    "is_v73",
    "load",
    "variables",
]

#: The one line shown when the optional dependency is missing.
INSTALL_HINT = "reading MATLAB v7.3 (HDF5) files needs the h5py library: pip install 'dsest[mat73]'"
#: The HDF5 signature, found after MATLAB's 512-byte header (the HDF5 user block).
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
HEADER_BYTES = 512
#: Top-level HDF5 members that are MATLAB's bookkeeping, not variables.
_HIDDEN = ("#refs#", "#subsystem#")
_NUMERIC = (
    "double",
    "single",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
)


def is_v73(path: Path) -> bool:
    """Whether ``path`` is a MATLAB v7.3 file: an HDF5 file behind a MAT-file header
    (version 0x0200 in the header, or the HDF5 signature at byte 512)."""
    with open(path, "rb") as fh:
        head = fh.read(HEADER_BYTES + len(HDF5_SIGNATURE))
    version = head[124:128]
    return version in (b"\x00\x02IM", b"\x02\x00MI") or head[HEADER_BYTES:] == HDF5_SIGNATURE


def _h5py() -> Any:
    try:
        import h5py  # an optional extra: dsest[mat73]
    except ImportError as exc:
        raise ConfigError(INSTALL_HINT) from exc
    return h5py


def _class(obj: Any) -> str | None:
    value = obj.attrs.get("MATLAB_class")
    if value is None:
        return None
    return value.decode("ascii", "replace") if isinstance(value, bytes) else str(value)


def _squeezed(arr: np.ndarray) -> Any:
    """MATLAB array (already in MATLAB's axis order) squeezed as ``loadmat`` squeezes it."""
    out = np.squeeze(arr)
    return out[()] if out.ndim == 0 else out


class _Converter:
    """Converts HDF5 objects of one open file to loadmat-like Python values."""

    def __init__(self, h5py: Any, file: Any, path: Path) -> None:
        self.h5py = h5py
        self.file = file
        self.path = path

    def fail(self, name: str, problem: str) -> InputError:
        return InputError(f"variable {excerpt(name.lstrip('/'))}: {problem}", file=self.path)

    def value(self, obj: Any) -> Any:
        cls = _class(obj)
        if isinstance(obj, self.h5py.Group):
            if "MATLAB_sparse" in obj.attrs:
                raise self.fail(obj.name, "is a sparse matrix; save it with full()")
            if cls not in (None, "struct"):
                raise self.opaque(obj.name, cls)
            return self.struct(obj)
        if obj.attrs.get("MATLAB_empty", 0):
            return "" if cls == "char" else np.zeros(0)
        if cls in ("cell", None) and obj.dtype == self.h5py.ref_dtype:
            return self.cell(obj)
        data = obj[()]
        arr = np.asarray(data).T  # column-major on disk: reverse the axes
        if cls == "char":
            return self.text(arr)
        if cls == "logical":
            return _squeezed(arr.astype(bool))
        if arr.dtype.names is not None and {"real", "imag"} <= set(arr.dtype.names):
            return _squeezed(arr["real"] + 1j * arr["imag"])
        if cls not in _NUMERIC and cls is not None:
            raise self.opaque(obj.name, cls)
        return _squeezed(arr)

    def opaque(self, name: str, cls: str) -> InputError:
        """A MATLAB object (``timeseries``, ``string``, a class instance): opaque bytes."""
        return self.fail(
            name,
            f"is a MATLAB {excerpt(cls)} object, which only MATLAB can "
            "read; save its data as arrays or a struct (for a timeseries "
            "ts: struct(ts), or ts.Time and ts.Data)",
        )

    @staticmethod
    def text(arr: np.ndarray) -> Any:
        codes = np.atleast_2d(arr.astype(np.uint16))
        rows = ["".join(map(chr, row)) for row in codes]
        return rows[0] if len(rows) == 1 else np.array(rows, dtype=object)

    def deref(self, ref: Any) -> Any:
        if not ref:
            return np.zeros(0)
        return self.value(self.file[ref])

    def cell(self, obj: Any) -> Any:
        refs = np.asarray(obj[()]).T
        out = np.empty(refs.shape, dtype=object)
        for index, ref in np.ndenumerate(refs):
            out[index] = self.deref(ref)
        return _squeezed(out)

    def fields(self, group: Any) -> list[str]:
        names = group.attrs.get("MATLAB_fields")
        if names is None:
            return list(group.keys())
        return [
            "".join(np.asarray(n).astype(str)) if not isinstance(n, bytes) else n.decode()
            for n in names
        ]

    def struct(self, group: Any) -> Any:
        names = [n for n in self.fields(group) if n in group]
        members = [group[n] for n in names]
        # A struct array: every field a dataset of references without a class of its own
        # (a scalar struct's cell field has MATLAB_class 'cell').
        if members and all(
            isinstance(m, self.h5py.Dataset)
            and _class(m) is None
            and m.dtype == self.h5py.ref_dtype
            for m in members
        ):
            refs = [np.asarray(m[()]).T.ravel(order="F") for m in members]
            count = refs[0].size
            elements = [
                {n: self.deref(r[i]) for n, r in zip(names, refs, strict=True)}
                for i in range(count)
            ]
            return elements[0] if count == 1 else elements
        return {n: self.value(m) for n, m in zip(names, members, strict=True)}


def variables(path: Path) -> list[str]:
    """The variable names of a v7.3 file (for error messages; [] when unreadable)."""
    try:
        h5py = _h5py()
        with h5py.File(path, "r") as f:
            return [k for k in f if k not in _HIDDEN]
    except Exception:  # only for an error message
        return []


def load(path: Path, names: list[str]) -> dict[str, Any]:
    """The variables ``names`` of the v7.3 file ``path`` (those present), as
    ``scipy.io.loadmat(path, simplify_cells=True)`` gives them for a v7 file.

    Raises :class:`ConfigError` without ``h5py``, :class:`InputError` for a file that
    is not readable HDF5 or a variable only MATLAB can read (objects, sparse).
    """
    h5py = _h5py()
    try:
        with h5py.File(path, "r") as f:
            convert = _Converter(h5py, f, path)
            return {n: convert.value(f[n]) for n in names if n in f and n not in _HIDDEN}
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError, IndexError) as exc:
        raise InputError(
            f"not a readable MATLAB v7.3 (HDF5) file ({type(exc).__name__}: {excerpt(str(exc))})",
            file=path,
        ) from exc
