"""A MATLAB v7.3 writer for the tests: h5py objects in the layout MATLAB's ``save -v7.3`` uses.

Written from MATLAB's documented HDF5 layout, independently of dsest's reader:
a 512-byte MAT-file header (the HDF5 user block), then per variable an HDF5
object with a ``MATLAB_class`` attribute, arrays stored column-major (the HDF5
shape is MATLAB's size reversed), ``char`` as UTF-16 code units, scalar structs
as groups, struct arrays and cells as datasets of object references into
``#refs#``, empty arrays as their size with ``MATLAB_empty``.

:func:`savemat73` takes what ``scipy.io.savemat`` takes (dicts for structs, numpy
structured arrays for struct arrays, object arrays for cells, strings), or what
``scipy.io.loadmat(..., squeeze_me=False)`` gives, so a v7 file and its v7.3 twin
come from the same variables.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import h5py
import numpy as np

HEADER = (
    b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Fri Dec 18 12:00:00 2026 "
    b"HDF5 schema 1.00 ."
)


def _objects(items: Any) -> np.ndarray:
    """A 1xN object array of ``items`` (without numpy broadcasting arrays into it)."""
    out = np.empty((1, len(items)), dtype=object)
    for i, item in enumerate(items):
        out[0, i] = item
    return out


class _Writer:
    def __init__(self, f: h5py.File) -> None:
        self.f = f
        self.refs = f.create_group("#refs#")
        self.names = (f"r{i}" for i in itertools.count())

    def put(self, parent: h5py.Group, name: str, value: Any) -> h5py.HLObject:
        if isinstance(value, dict):
            return self.struct(
                parent, name, list(value), [_objects([v]) for v in value.values()], (1, 1)
            )
        if isinstance(value, str):
            value = np.array([value])
        if isinstance(value, list | tuple):
            value = _objects(value)
        arr = np.asarray(value)
        if arr.ndim < 2:
            arr = arr.reshape(1, -1) if arr.ndim == 1 else arr.reshape(1, 1)
        if arr.dtype.names is not None:  # a struct (array)
            return self.struct(
                parent, name, list(arr.dtype.names), [arr[n] for n in arr.dtype.names], arr.shape
            )
        if arr.dtype.kind in "US":
            text = "".join(str(s) for s in arr.ravel())
            codes = np.array([[ord(c) for c in text]], dtype=np.uint16)
            return self.dataset(parent, name, codes, "char", MATLAB_int_decode=np.int32(2))
        if arr.dtype == object:
            refs = np.empty(arr.shape, dtype=h5py.ref_dtype)
            for index, item in np.ndenumerate(arr):
                refs[index] = self.put(self.refs, next(self.names), item).ref
            return self.dataset(parent, name, refs, "cell")
        if arr.size == 0:
            ds = parent.create_dataset(name, data=np.array(arr.shape, dtype=np.uint64))
            ds.attrs["MATLAB_class"] = np.bytes_("double")
            ds.attrs["MATLAB_empty"] = np.uint8(1)
            return ds
        if arr.dtype == bool:
            return self.dataset(parent, name, arr.astype(np.uint8), "logical")
        cls = {
            "f8": "double",
            "f4": "single",
            "i8": "int64",
            "i4": "int32",
            "u1": "uint8",
            "u2": "uint16",
            "i2": "int16",
        }[arr.dtype.str[1:]]
        return self.dataset(parent, name, arr, cls)

    def dataset(
        self, parent: h5py.Group, name: str, arr: np.ndarray, cls: str, **attrs: Any
    ) -> h5py.Dataset:
        ds = parent.create_dataset(name, data=np.ascontiguousarray(arr.T))  # column-major
        ds.attrs["MATLAB_class"] = np.bytes_(cls)
        for k, v in attrs.items():
            ds.attrs[k] = v
        return ds

    def struct(
        self,
        parent: h5py.Group,
        name: str,
        fields: list[str],
        columns: list[np.ndarray],
        shape: tuple[int, ...],
    ) -> h5py.Group:
        group = parent.create_group(name)
        group.attrs["MATLAB_class"] = np.bytes_("struct")
        vlen = h5py.vlen_dtype(np.dtype("S1"))
        names = np.empty(len(fields), dtype=object)
        names[:] = [np.array(list(f), dtype="S1") for f in fields]
        group.attrs.create("MATLAB_fields", names, dtype=vlen)
        scalar = int(np.prod(shape)) == 1
        for field, column in zip(fields, columns, strict=True):
            column = np.asarray(column, dtype=object).reshape(shape)
            if scalar:
                self.put(group, field, column.flat[0])
                continue
            refs = np.empty(shape, dtype=h5py.ref_dtype)
            for index, item in np.ndenumerate(column):
                refs[index] = self.put(self.refs, next(self.names), item).ref
            group.create_dataset(field, data=np.ascontiguousarray(refs.T))  # no class: refs
        return group


def savemat73(path: str | Path, variables: dict[str, Any]) -> Path:
    """Write ``variables`` to ``path`` as MATLAB's ``save(path, '-v7.3')`` would."""
    path = Path(path)
    with h5py.File(path, "w", userblock_size=512) as f:
        writer = _Writer(f)
        for name, value in variables.items():
            writer.put(f, name, value)
    header = HEADER.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as fh:
        fh.write(header.ljust(512, b"\x00"))
    return path
