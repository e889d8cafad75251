"""The fibre's tables where they are kept: baked natively once per (IOR, radial
roughness) (hrir.native.fibre_bake; numpy's hrir.fibre.azimuthal_table where the
library does not load), held in memory, and on disk in a folder the caller
names (the DB cache's: operators/adapters/cache.py), content-hashed by what they depend
on (hrir.fibre.Fibre.table_key), written to a temporary name and renamed, and
read back only when whole and finite (anything else is baked again)."""

from __future__ import annotations

import os
import tempfile
from collections import OrderedDict
from pathlib import Path

import numpy as np

from . import fibre as hrir_fibre
from . import native

_TABLES: OrderedDict[bytes, np.ndarray] = OrderedDict()  # by table key, most recent last
_SLICES: OrderedDict[hrir_fibre.Fibre, hrir_fibre.Slice] = OrderedDict()
KEEP = 8  # tables (2 MB each) and slices held in memory
FOLDER: Path | None = None  # where tables are kept on disk (set by the add-on: the DB cache's folder)


def file_name(key: bytes) -> str:
    return f"fibre-{key.hex()[:32]}.npy"


def _read(path: Path) -> np.ndarray | None:
    try:
        table = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    want = (hrir_fibre.TABLE_THETA, hrir_fibre.TABLE_U, hrir_fibre.TABLE_PHI, 4)
    if table.shape != want or table.dtype != np.float64 or not np.all(np.isfinite(table)) or np.any(table < 0):
        return None
    return table


def _write(path: Path, table: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.save(f, table, allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)  # a cache that cannot be written is baked again next time


def table_of(fibre: hrir_fibre.Fibre, folder: Path | None = None) -> np.ndarray:
    """The azimuthal table of the fibre's (IOR, radial roughness)."""
    key = fibre.table_key()
    if key in _TABLES:
        _TABLES.move_to_end(key)
        return _TABLES[key]
    folder = folder if folder is not None else FOLDER
    path = Path(folder) / file_name(key) if folder is not None else None
    table = _read(path) if path is not None and path.exists() else None
    if table is None:
        table = native.fibre_bake(hrir_fibre.TABLE_SIZES, fibre.ior, fibre.radial_roughness)
        if path is not None:
            _write(path, table)
    table.setflags(write=False)
    _TABLES[key] = table
    while len(_TABLES) > KEEP:
        _TABLES.popitem(last=False)
    return table


def slice_of(fibre: hrir_fibre.Fibre, folder: Path | None = None) -> hrir_fibre.Slice:
    """The fibre's slice (hrir.fibre.material_slice) of its table, kept per fibre."""
    hit = _SLICES.get(fibre)
    if hit is not None:
        _SLICES.move_to_end(fibre)
        return hit
    piece = hrir_fibre.material_slice(fibre, table_of(fibre, folder))
    _SLICES[fibre] = piece
    while len(_SLICES) > KEEP:
        _SLICES.popitem(last=False)
    return piece
