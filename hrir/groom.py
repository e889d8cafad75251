"""Grooms: strands as points and curve offsets, from arrays, Blender Curves data,
Cem Yuksel's `.hair` files and AMD TressFX `.tfx` files (../shared/data/README.md).

A Groom is always valid: finite float32 points, at least two points and a
nonzero length per strand, points root to tip, Z up. Readers check every size
against the file before reading, so a malformed file raises GroomError naming
the file and the problem instead of reading past its end.
"""

from __future__ import annotations

import dataclasses
import os
import struct
from pathlib import Path

import numpy as np

from . import vectors


class GroomError(ValueError):
    """A groom that cannot be used as given; the message names the file or strand."""


@dataclasses.dataclass(frozen=True, eq=False)
class Groom:
    points: np.ndarray  # float32, N x 3, strands back to back, root first
    offsets: np.ndarray  # int64, strands + 1: strand i is points[offsets[i]:offsets[i + 1]]
    radii: np.ndarray | None = None  # float32, N, or None
    source: str = "arrays"
    skipped: int = 0  # bad strands left out when asked to skip them

    @property
    def strand_count(self) -> int:
        return len(self.offsets) - 1

    @property
    def counts(self) -> np.ndarray:
        return np.diff(self.offsets)

    def strand(self, i: int) -> np.ndarray:
        return self.points[self.offsets[i] : self.offsets[i + 1]]

    def roots(self) -> np.ndarray:
        return self.points[self.offsets[:-1]]

    def lengths(self) -> np.ndarray:
        """Arc length of every strand."""
        seg = vectors.lengths(np.diff(self.points, axis=0))
        inner = np.ones(len(self.points) - 1, bool)
        inner[self.offsets[1:-1] - 1] = False  # the jumps between strands
        cum = np.concatenate([[0.0], np.cumsum(np.where(inner, seg, 0.0))])
        return cum[self.offsets[1:] - 1] - cum[self.offsets[:-1]]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return vectors.bounds(self.points)


# A strand shorter than this share of the groom's size, or than MIN_LENGTH world
# units, has no direction the fit can use (its squared segments underflow float32).
MIN_RELATIVE_LENGTH = 1e-6
MIN_LENGTH = 1e-12
_CHUNK = 1 << 18  # points a pass: bounded scratch memory whatever the groom's size


def _strand_boxes(points: np.ndarray, offsets: np.ndarray):
    """Per strand: whether any point is not finite, and the box (lo, hi) of its
    finite points; chunked over strands so scratch memory stays ~_CHUNK points."""
    n = len(offsets) - 1
    bad = np.zeros(n, bool)
    lo, hi = np.zeros((n, 3), np.float64), np.zeros((n, 3), np.float64)
    first = 0
    while first < n:
        last = int(np.searchsorted(offsets, offsets[first] + _CHUNK, side="right")) - 1
        last = min(max(last, first + 1), n)
        part = points[offsets[first] : offsets[last]]
        local = offsets[first : last + 1] - offsets[first]
        live = np.flatnonzero(np.diff(local) > 0) + first
        if len(part):
            finite = np.isfinite(part).all(axis=1)
            starts = local[live - first]
            bad[live] = np.logical_or.reduceat(~finite, starts)
            safe = part if finite.all() else np.where(finite[:, None], part, 0)
            lo[live] = np.minimum.reduceat(safe, starts, axis=0)
            hi[live] = np.maximum.reduceat(safe, starts, axis=0)
        first = last
    return bad, lo, hi


def _bad_strands(points: np.ndarray, offsets: np.ndarray):
    """A mask of the strands that cannot be used, and what is wrong with strand i."""
    counts = np.diff(offsets)
    bad_point, lo, hi = _strand_boxes(points, offsets)
    spread = (hi - lo).max(axis=1)
    usable = (counts >= 2) & ~bad_point & (spread > 0)
    size = float((hi[usable].max(axis=0) - lo[usable].min(axis=0)).max()) if usable.any() else 0.0
    bad = (counts < 2) | bad_point | (spread <= max(MIN_LENGTH, MIN_RELATIVE_LENGTH * size))

    def problem(i: int) -> str:
        if counts[i] < 2:
            return f"has {counts[i]} point(s); a strand needs at least 2"
        if bad_point[i]:
            return "has NaN or Inf coordinates"
        if spread[i] <= 0:
            return "has zero length (all its points coincide)"
        return f"is {spread[i]:.3g} long, too short to fit beside the groom's size {size:.3g}"

    return bad, problem


def from_arrays(points, offsets, radii=None, *, skip_bad: bool = False, source: str = "arrays") -> Groom:
    """A Groom from N x 3 points and strands + 1 offsets (optional N radii).

    Bad strands (fewer than two points, NaN/Inf, no length beside the groom's
    size) raise GroomError naming the first one, or with `skip_bad` are left
    out and counted.
    """
    points = np.asarray(points)
    offsets = np.asarray(offsets)
    if points.ndim != 2 or points.shape[1] != 3 or not np.issubdtype(points.dtype, np.number):
        raise GroomError(f"{source}: points must be N x 3 numbers, not {points.shape} {points.dtype}")
    # float32 from the start: what the Groom keeps, so a length checked here is the
    # length stored (a float64 out of float32's range becomes Inf and is caught)
    with np.errstate(over="ignore", invalid="ignore"):
        points = np.ascontiguousarray(points, np.float32)
    if offsets.ndim != 1 or len(offsets) < 1 or not np.issubdtype(offsets.dtype, np.integer):
        raise GroomError(f"{source}: offsets must be a 1-D integer array of strands + 1 entries")
    offsets = offsets.astype(np.int64)
    if offsets[0] != 0 or offsets[-1] != len(points) or np.any(np.diff(offsets) < 0):
        raise GroomError(f"{source}: offsets must rise from 0 to the point count {len(points)}")
    if radii is not None:
        radii = np.asarray(radii, dtype=np.float32)
        if radii.shape != (len(points),):
            raise GroomError(f"{source}: radii must have one value per point ({len(points)}), not {radii.shape}")
        radii = np.where(np.isfinite(radii) & (radii > 0), radii, np.nan)
    if len(offsets) == 1:
        raise GroomError(f"{source}: the groom has no strands")
    bad, problem = _bad_strands(points, offsets)
    skipped = int(bad.sum())
    if skipped:
        if not skip_bad:
            strand = int(np.argmax(bad))
            more = f" ({skipped - 1} more bad strands)" if skipped > 1 else ""
            raise GroomError(
                f"{source}: strand {strand} {problem(strand)}{more}; choose to skip bad strands to use the rest"
            )
        keep = ~bad
        if not keep.any():
            raise GroomError(f"{source}: none of its {len(keep)} strands is usable")
        counts = np.diff(offsets)
        mask = np.repeat(keep, counts)
        points = points[mask]
        radii = radii[mask] if radii is not None else None
        offsets = np.concatenate([[0], np.cumsum(counts[keep])])
    if radii is not None and np.isnan(radii).any():
        fill = np.nanmedian(radii) if not np.isnan(radii).all() else None
        radii = None if fill is None else np.where(np.isnan(radii), fill, radii)
    return Groom(
        points=np.ascontiguousarray(points, np.float32),
        offsets=offsets,
        radii=None if radii is None else np.asarray(radii, np.float32),
        source=source,
        skipped=skipped,
    )


def from_strands(strands, *, skip_bad: bool = False, source: str = "strands") -> Groom:
    """A Groom from a list of (n_i x 3) arrays, root first."""
    strands = [np.asarray(s, np.float64).reshape(-1, 3) for s in strands]
    offsets = np.concatenate([[0], np.cumsum([len(s) for s in strands])]).astype(np.int64)
    points = np.concatenate(strands) if strands else np.zeros((0, 3))
    return from_arrays(points, offsets, skip_bad=skip_bad, source=source)


def from_curves(positions, curve_offsets, radii=None, matrix=None, *, skip_bad: bool = False, source="Curves"):
    """A Groom from Blender Curves data (positions, curve offsets, optional radius
    attribute) moved to world space by the object's 4 x 4 `matrix`."""
    positions = np.asarray(positions, np.float64).reshape(-1, 3)
    if matrix is not None:
        m = np.asarray(matrix, np.float64).reshape(4, 4)
        positions = positions @ m[:3, :3].T + m[:3, 3]
        if radii is not None:
            radii = np.asarray(radii, np.float64) * abs(np.linalg.det(m[:3, :3])) ** (1.0 / 3.0)
    return from_arrays(positions, curve_offsets, radii, skip_bad=skip_bad, source=source)


# --- files -------------------------------------------------------------------------

HAIR_HEADER = struct.Struct("<4sIIIIff3f88s")  # 128 bytes


def _head(path: Path, size: int) -> bytes:
    """The first `size` bytes of a file (fewer if it is shorter): headers are
    checked against the file's size before any array is read."""
    with open(path, "rb") as f:
        return f.read(size)


def _array(path: Path, dtype: str, count: int, offset: int) -> np.ndarray:
    """`count` items at byte `offset` (already checked to lie inside the file)."""
    out = np.fromfile(path, dtype=dtype, count=count, offset=offset)
    if len(out) != count:  # the file shrank since its size was checked
        raise GroomError(f"{path}: {len(out)} of {count} values could be read — the file changed while read")
    return out


def read_hair(path, *, skip_bad: bool = False) -> Groom:
    """Cem Yuksel's HAIR format: 128-byte header, then the arrays its bits announce."""
    path = Path(path)
    name = str(path)
    file_size = path.stat().st_size
    head = _head(path, HAIR_HEADER.size)
    if len(head) < HAIR_HEADER.size:
        raise GroomError(f"{name}: {file_size} bytes is shorter than the 128-byte HAIR header")
    magic, hairs, npoints, bits, dseg, dthick, _dtrans, *_ = HAIR_HEADER.unpack_from(head)
    if magic != b"HAIR":
        raise GroomError(f"{name}: not a HAIR file (bad magic {magic!r})")
    if not bits & 2:
        raise GroomError(f"{name}: the file has no points array")
    sizes = [(1, hairs * 2), (2, npoints * 12), (4, npoints * 4), (8, npoints * 4), (16, npoints * 12)]
    expected = HAIR_HEADER.size + sum(n for bit, n in sizes if bits & bit)
    if file_size != expected:
        raise GroomError(
            f"{name}: {file_size} bytes, but the header announces {hairs} strands and {npoints} points "
            f"({expected} bytes)" + (" — truncated" if file_size < expected else "")
        )
    at = HAIR_HEADER.size
    if bits & 1:
        segments = _array(path, "<u2", hairs, at).astype(np.int64)  # bounded by the file size
        at += hairs * 2
    else:
        # no segments array: every strand has the default count; check before allocating
        if hairs * (dseg + 1) != npoints:
            raise GroomError(
                f"{name}: {hairs} strands of {dseg} segments make {hairs * (dseg + 1)} points; "
                f"the header says {npoints} (truncated or corrupt)"
            )
        segments = np.full(hairs, dseg, np.int64)
    counts = segments + 1
    if counts.sum() != npoints:
        raise GroomError(f"{name}: the strands' segments add up to {counts.sum()} points, the header says {npoints}")
    offsets = np.concatenate([[0], np.cumsum(counts)])
    del segments, counts
    points = _array(path, "<f4", npoints * 3, at).reshape(-1, 3)
    at += npoints * 12
    if bits & 4:
        radii = _array(path, "<f4", npoints, at) * 0.5
    else:
        radii = np.full(npoints, dthick * 0.5, np.float32) if dthick > 0 else None
    return from_arrays(points, offsets, radii, skip_bad=skip_bad, source=name)


TFX3_HEADER = 296
TFX4_HEADER = 160


def read_tfx(path, *, skip_bad: bool = False) -> Groom:
    """AMD TressFX 3 (float3 positions) or 4 (float4, w a pin flag); Y up turned Z up."""
    path = Path(path)
    name = str(path)
    file_size = path.stat().st_size
    data = _head(path, TFX3_HEADER)  # the larger header; the arrays are read below
    if len(data) < 12:
        raise GroomError(f"{name}: {file_size} bytes is too short for a TressFX header")
    (version,) = struct.unpack_from("<f", data)
    strands, per = struct.unpack_from("<II", data, 4)
    if not np.isfinite(version) or int(version) not in (3, 4):
        raise GroomError(f"{name}: TressFX version {version!r} is not 3.x or 4.x")
    if int(version) == 4:
        header, stride = TFX4_HEADER, 4
        if file_size < header:
            raise GroomError(f"{name}: truncated inside its 160-byte TressFX 4 header")
        (offset,) = struct.unpack_from("<I", data, 12)
    else:
        header, stride = TFX3_HEADER, 3
        if file_size < header:
            raise GroomError(f"{name}: truncated inside its 296-byte TressFX 3 header")
        (offset,) = struct.unpack_from("<I", data, 144)
        offset = offset or header
    if strands == 0:
        raise GroomError(f"{name}: the header says the groom has no strands")
    if per < 2:
        raise GroomError(f"{name}: {per} vertices per strand; a strand needs at least 2")
    need = offset + strands * per * stride * 4
    if offset < header or need > file_size:
        raise GroomError(
            f"{name}: {strands} strands x {per} vertices at byte {offset} need {need} bytes, the file has {file_size}"
            " — truncated or corrupt"
        )
    if int(version) == 4:  # every block the header places must fit in the file too
        blocks = zip(
            struct.unpack_from("<4I", data, 16),
            (8 * strands, 8 * strands * per, 4 * strands, 16 * strands * per),
            strict=True,
        )
        for at, size in blocks:
            if at and at + size > file_size:
                raise GroomError(
                    f"{name}: a block at byte {at} of {size} bytes runs past the end ({file_size})"
                    " — truncated or corrupt"
                )
    points = np.empty((strands * per, 3), np.float32)  # Y up -> Z up, float32 as stored
    with open(path, "rb") as f:  # in chunks: the file's float4 rows are never all in memory
        f.seek(offset)
        for at in range(0, len(points), _CHUNK):
            n = min(_CHUNK, len(points) - at)
            raw = np.fromfile(f, "<f4", n * stride)
            if len(raw) != n * stride:
                raise GroomError(f"{name}: the file ended at point {at + len(raw) // stride} — it changed while read")
            raw = raw.reshape(n, stride)
            points[at : at + n, 0], points[at : at + n, 1], points[at : at + n, 2] = raw[:, 0], -raw[:, 2], raw[:, 1]
    offsets = np.arange(strands + 1, dtype=np.int64) * per
    return from_arrays(points, offsets, skip_bad=skip_bad, source=name)


READERS = {".hair": read_hair, ".tfx": read_tfx}


def load(path: str | os.PathLike, *, skip_bad: bool = False) -> Groom:
    """A groom file, its format from its name (`.hair` or `.tfx`)."""
    path = Path(path)
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        raise GroomError(f"{path}: unknown groom format {path.suffix!r}; expected one of {sorted(READERS)}")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such groom file")
    if not path.is_file():
        raise GroomError(f"{path}: not a regular file (a folder, FIFO or device)")
    try:
        return reader(path, skip_bad=skip_bad)
    except MemoryError:
        size = path.stat().st_size
        raise GroomError(f"{path}: not enough memory to read its {size / 2**20:.0f} MiB of strands") from None
