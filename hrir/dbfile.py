"""The HRIR-DB file in numpy: the same bytes, checksum and checks as
native/src/file.c, for the fallback where the native library cannot load
(hrir/fallback.py). A file either side writes, the other reads.

Layout (native/src/internal.h, hrirdb_header; build.c, hrirdb_layout_of): a
152-byte header, then features f32[S, 3], weights f32[4] (the last 0), sigma
f32[S] padded to even, records f32[S, V, L, 2, P]; little-endian as written
here (the byte-order tag tells a reader of the other order).
"""

from __future__ import annotations

import contextlib
import os
import struct
import sys
import tempfile

import numpy as np

MAGIC = b"HRIRDB\r\n"
BYTE_ORDER_TAG = 0x01020304
# magic, version, byte order, header bytes, reserved; params (6 x u32, u64 seed,
# 8 x f64); record count, payload bytes, payload checksum, header checksum
HEADER = struct.Struct("=8s4I6IQ8d4Q")
HEADER_BYTES = HEADER.size  # 152
PARAM_ORDER = (
    "grid", "pixels", "samples", "view_bins", "light_bins", "max_strands", "seed",
    "sigma_min", "sigma_max", "c_alpha", "k_diffuse", "k_specular", "phong_exponent", "epsilon", "smooth_ratio",
)  # fmt: skip

M64 = (1 << 64) - 1
P1, P2 = 0x9E3779B185EBCA87, 0xC2B2AE3D27D4EB4F


def _rotl(x: int, r: int) -> int:
    return ((x << r) | (x >> (64 - r))) & M64


def checksum(data: bytes | np.ndarray) -> tuple[int, bool]:
    """file.c's hash (four Fletcher lanes over 64-bit words, then an avalanche)
    and whether any float32 in it is NaN or Inf: (hash, nonfinite)."""
    b = np.frombuffer(memoryview(data).cast("B"), np.uint8)
    total = b.size
    blocks = total // 32
    a = np.arange(1, 5, dtype=np.uint64)
    s = np.zeros(4, np.uint64)
    chunk = 1 << 18  # blocks at a time: 8 MiB
    with np.errstate(over="ignore"):
        for at in range(0, blocks, chunk):
            w = b[32 * at : 32 * min(blocks, at + chunk)].view("<u8").reshape(-1, 4)
            run = np.cumsum(w, axis=0, dtype=np.uint64) + a  # a after each block, wrapping as C does
            s += run.sum(axis=0, dtype=np.uint64)
            a = run[-1].copy()
    words = b[: total - total % 4].view("<f4")
    nonfinite = not bool(np.isfinite(words).all()) if words.size else False
    acc = (total * P1) & M64
    for k in range(4):
        acc = (_rotl(acc ^ int(a[k]), 27) * P1 + P2) & M64
        acc = (_rotl(acc ^ int(s[k]), 31) * P2 + P1) & M64
    tail = b[32 * blocks :].tobytes()
    i = 0
    for i in range(0, len(tail) - len(tail) % 4, 4):
        acc = (_rotl(acc ^ ((int.from_bytes(tail[i : i + 4], "little") * P1) & M64), 23) * P2) & M64
    for c in tail[len(tail) - len(tail) % 4 :]:
        acc = (_rotl(acc ^ ((c * P1) & M64), 11) * P2) & M64
    acc ^= acc >> 33
    acc = (acc * P2) & M64
    acc ^= acc >> 29
    acc = (acc * P1) & M64
    return acc ^ (acc >> 32), nonfinite


def layout(p: dict) -> dict:
    """Byte offsets of the payload's blocks from its start, and its end."""
    samples = p["samples"]
    rec = p["view_bins"] * p["light_bins"] * 2 * p["pixels"]
    out = {"features": 0, "weights": 4 * samples * 3}
    out["sigma"] = out["weights"] + 16
    out["records"] = out["sigma"] + 4 * (samples + (samples & 1))
    out["end"] = out["records"] + 4 * samples * rec
    return out


def file_bytes(p: dict) -> int:
    return HEADER_BYTES + layout(p)["end"]


def header(p: dict, version: int, digest: int) -> bytes:
    """The header of a payload whose checksum is `digest`, both checksums set."""
    records = p["samples"] * p["view_bins"] * p["light_bins"]
    values = [MAGIC, version, BYTE_ORDER_TAG, HEADER_BYTES, 0, *(p[k] for k in PARAM_ORDER)]
    blank = HEADER.pack(*values, records, layout(p)["end"], digest, 0)
    return HEADER.pack(*values, records, layout(p)["end"], digest, checksum(blank)[0])


def unpack_header(raw: bytes) -> dict:
    f = HEADER.unpack(raw)
    return {
        "magic": f[0], "version": f[1], "byte_order": f[2], "header_bytes": f[3],
        "params": dict(zip(PARAM_ORDER, f[5:20], strict=True)),
        "record_count": f[20], "payload_bytes": f[21], "payload_checksum": f[22], "header_checksum": f[23],
    }  # fmt: skip


def write(path: str, data: bytes) -> None:
    """Whole or not at all, as native/src/platform.c: "<path>.tmp-<pid>-XXXXXX"
    beside it, flushed, then put in its place (os.replace, which Windows refuses
    over a file another program holds open: the old file stays)."""
    folder, name = os.path.split(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{name}.tmp-{os.getpid()}-", dir=folder)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot create a temporary file beside {path}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if sys.platform != "win32":
            os.chmod(tmp, 0o644)  # mkstemp makes 0600; the cache is shared
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror}") from None
