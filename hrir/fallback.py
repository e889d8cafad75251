"""The native binding's face in numpy, for where the native library is missing
or cannot load (an unsupported platform, a blocked binary): hrir/native.py
hands this module out in its place, so hrir/db.py runs unchanged on it.

What it does is what the numpy paths already do: the DB built by the
reference tracer's arithmetic (hrir.tracer.trace_sector, vectorized over a
sector's views and lights), look-ups by brute force with the native index's
answers (exact nearest, ties to the lower index; the blend's float32 sums in
the native order), the file by hrir/dbfile.py (the same bytes and checks).
The on-line update and the compositor's frame have numpy paths of their own
(MapBuilder backend "numpy", composite.render native=False), chosen there.
Its cost is `bench fallback`.
"""

from __future__ import annotations

import math
import os
import stat

import numpy as np

from . import dbfile, fibre, tracer

FORMAT_VERSION = 1  # these constants are the native headers'; tests/test_fallback.py holds them equal
KMAX = 4
MAX_LIGHTS = 64  # the native update's SATF_UPDATE_MAX_LIGHTS
STATUS_EFORMAT, STATUS_EVERSION, STATUS_EENDIAN, STATUS_ETRUNCATED, STATUS_ECHECKSUM, STATUS_ENOTDB = 4, 5, 6, 7, 8, 11
LOOKUP_NEAREST, LOOKUP_BLEND = 0, 1
PARAM_FIELDS = dbfile.PARAM_ORDER

# native/src/sector.c's hrirdb_params_default and hrirdb_params_check (a test holds them equal)
_DEFAULTS = {
    "grid": 16, "pixels": 16, "samples": 1000, "view_bins": 16, "light_bins": 16, "max_strands": 12,
    "seed": 20060626, "sigma_min": 0.03, "sigma_max": 0.10, "c_alpha": 0.35, "k_diffuse": 0.8,
    "k_specular": 0.4, "phong_exponent": 16.0, "epsilon": 1e-4, "smooth_ratio": 6.0,
}  # fmt: skip
_INT_RANGES = {
    "grid": (2, 256), "pixels": (1, 256), "samples": (1, 1 << 20), "view_bins": (1, 720),
    "light_bins": (1, 720), "max_strands": (0, 256),
}  # fmt: skip
_FLOAT_RANGES = {  # (low, high, low excluded)
    "sigma_min": (0.0, 1.0, True), "sigma_max": (0.0, 1.0, True), "c_alpha": (0.0, 1e6, True),
    "k_diffuse": (0.0, 100.0, False), "k_specular": (0.0, 100.0, False), "phong_exponent": (0.0, 1e4, False),
    "epsilon": (0.0, 0.5, True), "smooth_ratio": (0.0, 10.0, False),
}  # fmt: skip


class FormatError(ValueError):
    """A file that is not a usable HRIR-DB; args = (message, status)."""


class Cancelled(Exception):
    """A build stopped by its progress callback."""


def _params_from_dict(d) -> dict:
    p = dict(_DEFAULTS)
    if d is None:
        return p
    if not isinstance(d, dict):
        raise TypeError("params must be a dict")
    for key, value in d.items():
        if not isinstance(key, str):
            raise ValueError("params keys must be strings")
        if key not in p:
            raise ValueError(f"unknown DB parameter {key!r}")
        if key in _FLOAT_RANGES:
            p[key] = float(value)
            continue
        if not isinstance(value, int):
            raise ValueError(f"DB parameter {key} must be an int")
        if value < 0 or value >= (1 << (64 if key == "seed" else 32)):
            raise ValueError(f"DB parameter {key} = {value!r} is out of range")
        p[key] = int(value)
    return p


def _check(p: dict) -> dict:
    for name, (lo, hi) in _INT_RANGES.items():
        if not lo <= p[name] <= hi:
            raise ValueError(f"{name} = {p[name]} is outside [{lo}, {hi}]")
    for name, (lo, hi, open_lo) in _FLOAT_RANGES.items():
        v = p[name]
        if not math.isfinite(v) or v < lo or v > hi or (open_lo and v == lo):
            raise ValueError(f"{name} = {v:g} is outside {'(' if open_lo else '['}{lo:g}, {hi:g}]")
    if p["sigma_min"] > p["sigma_max"]:
        raise ValueError(f"sigma_min = {p['sigma_min']:g} is larger than sigma_max = {p['sigma_max']:g}")
    size = p["samples"] * p["view_bins"] * p["light_bins"] * 2.0 * p["pixels"] * 4
    if size > 4.0 * 1024**3:
        raise ValueError(
            f"samples x view_bins x light_bins x pixels makes {size / 1024**2:.0f} MiB of records, "
            "over the 4096 MiB limit"
        )
    return p


def default_params() -> dict:
    return dict(_DEFAULTS)


def check_params(d) -> dict:
    return _check(_params_from_dict(d))


def file_bytes(d) -> int:
    return dbfile.file_bytes(check_params(d))


class _Params:
    """Attribute access to a parameter dict (what tracer.py reads)."""

    def __init__(self, d: dict):
        self.__dict__.update(d)


# --- the DB -----------------------------------------------------------------------


class DB:
    """A built or loaded HRIR-DB, its file image in memory as the native one keeps it."""

    def __init__(self, params: dict, payload: np.ndarray, steps: int = 0, digest: int | None = None):
        self._p = params
        self._payload = payload  # uint8, the file's bytes after the header
        self._steps = steps
        lay = dbfile.layout(params)
        f32 = payload.view(np.float32)
        s = params["samples"]
        self._features = f32[: 3 * s].reshape(s, 3)
        self._weights = f32[lay["weights"] // 4 : lay["weights"] // 4 + 3]
        self._sigma = f32[lay["sigma"] // 4 : lay["sigma"] // 4 + s]
        shape = (s, params["view_bins"], params["light_bins"], 2, params["pixels"])
        self._records = f32[lay["records"] // 4 :].reshape(shape)
        self._checksum = dbfile.checksum(payload)[0] if digest is None else digest  # load hashed it already
        self._points = self._features.astype(np.float64) * self._weights.astype(np.float64)
        a = self._records[:, :, :, 1, :]
        self._alpha_per_view = bool((a == a[:, :, :1, :]).all())

    def params(self) -> dict:
        return dict(self._p)

    def info(self) -> dict:
        return {"checksum": self._checksum, "build_steps": self._steps}

    def save(self, path) -> None:
        head = dbfile.header(self._p, FORMAT_VERSION, self._checksum)
        dbfile.write(os.fsdecode(path), head + self._payload.tobytes())

    def copy_features(self, out):
        out[...] = self._features

    def copy_sigma(self, out):
        out[...] = self._sigma

    def copy_records(self, out):
        out[...] = self._records

    def copy_weights(self, out):
        out[...] = self._weights

    def _knn(self, tau: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest samples of each query (ties to the lower index) and their squared distances."""
        _finite(tau, "tau")
        q = tau.astype(np.float64) * self._weights.astype(np.float64)
        ids = np.empty((len(q), k), np.int64)
        d2 = np.empty((len(q), k))
        rows = max(1, (1 << 22) // max(1, len(self._points)))
        for at in range(0, len(q), rows):
            diff = self._points[None, :, :] - q[at : at + rows, None, :]
            d = diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + diff[..., 2] * diff[..., 2]
            order = _k_smallest(d, k)
            ids[at : at + rows] = order
            d2[at : at + rows] = np.take_along_axis(d, order, axis=1)
        return ids, d2

    def _k(self) -> int:
        return min(KMAX, self._p["samples"])

    def nearest(self, tau, out, threads: int = 0):
        out[...] = self._knn(np.asarray(tau), 1)[0][:, 0]

    def neighbours(self, tau, out_ids, out_weights, threads: int = 0):
        ids, d2 = self._knn(np.asarray(tau), self._k())
        w = 1.0 / (d2 + 1e-12)
        w /= w.sum(axis=1, keepdims=True)
        out_ids[...] = -1
        out_weights[...] = 0.0
        out_ids[:, : ids.shape[1]] = ids
        out_weights[:, : ids.shape[1]] = w

    def lookup(self, tau, phi_v, phi_l, out_e, out_alpha, mode: int = 0, threads: int = 0):
        tau, phi_v, phi_l = np.asarray(tau), np.asarray(phi_v), np.asarray(phi_l)
        _finite(phi_v, "phi_v")
        _finite(phi_l, "phi_l")
        if mode not in (LOOKUP_NEAREST, LOOKUP_BLEND):
            raise ValueError(f"mode = {mode} is not a look-up mode")
        if mode == LOOKUP_BLEND:
            ids = np.empty((len(tau), KMAX), np.int64)
            w = np.empty((len(tau), KMAX))
            self.neighbours(tau, ids, w)
            self.blend(ids, w, phi_v, phi_l, out_e, out_alpha)
            return
        near = self._knn(tau, 1)[0][:, 0]
        v, ll = self._p["view_bins"], self._p["light_bins"]
        bv = np.floor(_bin_position(phi_v, v) + 0.5).astype(np.int64) % v
        bl = np.floor(_bin_position(phi_l, ll) + 0.5).astype(np.int64) % ll
        r = self._records[near, bv, bl]
        out_e[...] = r[:, 0]
        out_alpha[...] = r[:, 1]

    def blend(self, ids, weights, phi_v, phi_l, out_e, out_alpha, threads: int = 0):
        """native/src/index.c's hrirdb_record_corners and weighted sums: float32
        products added in the native corner order, so the same bits."""
        ids, weights = np.asarray(ids), np.asarray(weights)
        phi_v, phi_l = np.asarray(phi_v), np.asarray(phi_l)
        _check_neighbours(ids, weights, phi_v, phi_l, self._p["samples"])
        v, ll = self._p["view_bins"], self._p["light_bins"]
        xv, xl = _bin_position(phi_v, v), _bin_position(phi_l, ll)
        v0, l0 = xv.astype(np.int64), xl.astype(np.int64)
        fv, fl = xv - v0, xl - l0
        bv = (v0, np.where(v0 + 1 < v, v0 + 1, 0))
        bl = (l0, np.where(l0 + 1 < ll, l0 + 1, 0))
        wv = (np.ones_like(fv) if v == 1 else 1.0 - fv, fv)
        wl = (np.ones_like(fl) if ll == 1 else 1.0 - fl, fl)
        nx, ny = (2 if v > 1 else 1), (2 if ll > 1 else 1)
        e = np.zeros(out_e.shape, np.float32)
        a = np.zeros(out_alpha.shape, np.float32)
        safe = np.maximum(ids, 0)
        for s in range(KMAX):
            used = ids[:, s] >= 0
            for x in range(nx):
                for y in range(ny):
                    w = np.where(used, weights[:, s] * wv[x] * wl[y], 0.0).astype(np.float32)
                    e += w[:, None] * self._records[safe[:, s], bv[x], bl[y], 0]
                    if not self._alpha_per_view:
                        a += w[:, None] * self._records[safe[:, s], bv[x], bl[y], 1]
                if self._alpha_per_view:
                    w = np.where(used, weights[:, s] * wv[x], 0.0).astype(np.float32)
                    a += w[:, None] * self._records[safe[:, s], bv[x], bl[0], 1]
        out_e[...] = e
        out_alpha[...] = np.minimum(a, np.float32(1.0))


def _k_smallest(d: np.ndarray, k: int) -> np.ndarray:
    """Per row the indices of the k smallest values, ascending, ties to the lower
    index (what a stable sort's first k are, as the native index answers), in
    O(columns) a row: the k-th value by partition, then every smaller one and
    the lowest-indexed equal ones."""
    if k >= d.shape[1]:
        return np.argsort(d, axis=1, kind="stable")[:, :k]
    kth = np.partition(d, k - 1, axis=1)[:, k - 1 : k]
    below, equal = d < kth, d == kth
    take = below | (equal & (np.cumsum(equal, axis=1) <= k - below.sum(1, keepdims=True)))
    chosen = np.nonzero(take)[1].reshape(len(d), k)  # in index order
    by_value = np.argsort(np.take_along_axis(d, chosen, axis=1), axis=1, kind="stable")
    return np.take_along_axis(chosen, by_value, axis=1)


def _finite(x: np.ndarray, name: str):
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise ValueError(f"{name} holds NaN or Inf (element {bad[0]})")


def _bin_position(phi: np.ndarray, bins: int) -> np.ndarray:
    """index.c's bin_position: phi (float32) in radians to [0, bins)."""
    u = np.asarray(phi, np.float32).astype(np.float64)
    two_pi = 2.0 * math.pi
    u = np.where(np.abs(u) < two_pi, u, np.fmod(u, two_pi))
    u = np.where(u < 0.0, u + two_pi, u)
    x = u * bins / two_pi
    return np.where(x >= bins, x - bins, x)


def _check_neighbours(ids, weights, phi_v, phi_l, samples: int):
    """hrirdb_blend's checks, with its messages, the first failing query's
    (vectorized: the numpy update passes every record it blends through here)."""
    _finite(phi_v, "phi_v")
    _finite(phi_l, "phi_l")
    ids, weights = np.asarray(ids), np.asarray(weights, np.float64)
    ended = np.zeros(ids.shape, bool)
    ended[:, 1:] = np.logical_or.accumulate(ids[:, :-1] < 0, axis=1)
    bad_id = (ids < -1) | (ids >= samples) | ((ids == -1) & (weights != 0.0)) | ((ids >= 0) & ended)
    with np.errstate(invalid="ignore"):
        bad_w = ~(np.isfinite(weights) & (weights >= 0.0) & (weights <= 1.0))
    none = ids[:, 0] < 0
    if not (bad_id.any() or bad_w.any() or none.any()):
        return
    order = np.flatnonzero((bad_id | bad_w).any(axis=1) | none)
    i = int(order[0])
    for s in range(KMAX):  # within the query, as the native loop finds them
        n, w = int(ids[i, s]), float(weights[i, s])
        if bad_id[i, s]:
            raise ValueError(
                f"neighbour {s} of query {i} is {n}: not a sample of this DB (0..{samples - 1}, then -1 with weight 0)"
            )
        if bad_w[i, s]:
            raise ValueError(f"weight {s} of query {i} is {w:g}: not in [0, 1]")
    raise ValueError(f"query {i} has no neighbour")


# --- build and load -------------------------------------------------------------


def build(params=None, threads: int = 0, progress=None) -> DB:
    """The DB by the numpy tracer, one sector at a time; progress(done, total)
    after each, a truthy return cancelling."""
    if progress is not None and not callable(progress):
        raise TypeError("progress must be callable or None")
    if threads < 0:
        raise ValueError("threads must be >= 0 (0: all cores)")
    p = check_params(params)
    lay = dbfile.layout(p)
    payload = np.zeros(lay["end"], np.uint8)
    f32 = payload.view(np.float32)
    s = p["samples"]
    features = f32[: 3 * s].reshape(s, 3)
    sigma = f32[lay["sigma"] // 4 : lay["sigma"] // 4 + s]
    records = f32[lay["records"] // 4 :].reshape(s, p["view_bins"], p["light_bins"], 2, p["pixels"])
    attrs = _Params(p)
    steps = 0
    for i in range(s):
        density, mean_width = tracer.sample_sector(attrs, i)
        features[i] = tracer.features(density)
        sigma[i] = mean_width
        records[i], counted = tracer.trace_sector(attrs, density, mean_width)
        steps += counted
        if progress is not None and progress(i + 1, s):
            raise Cancelled("the build was cancelled")
    top = float(features[:, 0].max())
    first = np.float32(1.0) / np.float32(top) if top > 1e-12 else np.float32(1.0)  # build.c's float32 division
    f32[lay["weights"] // 4 : lay["weights"] // 4 + 4] = (first, 1.0, 1.0, 0.0)
    if not np.isfinite(f32).all():
        raise FormatError("the numpy build made NaN or Inf records", STATUS_EFORMAT)
    return DB(p, payload, steps)


def load(path) -> DB:
    """Read and verify a DB file, as native/src/file.c does, with its messages."""
    path = os.fsdecode(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot open {path}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise OSError(f"{path} is not a regular file")
    with open(path, "rb") as f:
        raw = f.read()
    return _adopt(raw, path)


def _fail(message: str, code: int):
    raise FormatError(message, code)


def _adopt(raw: bytes, name: str) -> DB:
    size = len(raw)
    if size < dbfile.HEADER_BYTES:
        if size and raw[:8] == dbfile.MAGIC[: min(8, size)]:
            _fail(f"{name} is truncated inside its header ({size} bytes)", STATUS_ETRUNCATED)
        _fail(f"{name} is not an HRIR-DB file ({size} bytes)", STATUS_ENOTDB)
    h = dbfile.unpack_header(raw[: dbfile.HEADER_BYTES])
    if h["magic"] != dbfile.MAGIC:
        _fail(f"{name} is not an HRIR-DB file (bad magic)", STATUS_ENOTDB)
    if h["byte_order"] == int.from_bytes(dbfile.BYTE_ORDER_TAG.to_bytes(4, "little"), "big"):
        _fail(f"{name} was written with the other byte order", STATUS_EENDIAN)
    if h["byte_order"] != dbfile.BYTE_ORDER_TAG:
        _fail(f"{name} has a corrupt byte-order tag", STATUS_EFORMAT)
    if h["version"] != FORMAT_VERSION:
        _fail(f"{name} has format version {h['version']}; this build reads version {FORMAT_VERSION}", STATUS_EVERSION)
    if h["header_bytes"] != dbfile.HEADER_BYTES:
        _fail(f"{name} has a header of {h['header_bytes']} bytes, not {dbfile.HEADER_BYTES}", STATUS_EFORMAT)
    blank = raw[: dbfile.HEADER_BYTES - 8] + bytes(8)
    if dbfile.checksum(blank)[0] != h["header_checksum"]:
        _fail(f"{name}: the header checksum does not match", STATUS_ECHECKSUM)
    p = h["params"]
    try:
        _check(p)
    except ValueError as exc:
        _fail(f"{name}: bad build parameters: {exc}", STATUS_EFORMAT)
    end = dbfile.layout(p)["end"]
    if h["payload_bytes"] != end or h["record_count"] != p["samples"] * p["view_bins"] * p["light_bins"]:
        _fail(f"{name}: the record counts disagree with the parameters", STATUS_EFORMAT)
    want = dbfile.HEADER_BYTES + end
    if size < want:
        _fail(f"{name} is truncated: {size} bytes of {want}", STATUS_ETRUNCATED)
    if size > want:
        _fail(f"{name} has {size - want} bytes after its records", STATUS_EFORMAT)
    payload = np.frombuffer(raw, np.uint8, offset=dbfile.HEADER_BYTES).copy()
    digest, nonfinite = dbfile.checksum(payload)
    if digest != h["payload_checksum"]:
        _fail(f"{name} is corrupt: the records do not match their checksum", STATUS_ECHECKSUM)
    weights = payload.view(np.float32)[dbfile.layout(p)["weights"] // 4 :][:3]
    if nonfinite or not (weights > 0).all():
        _fail(f"{name} holds NaN, Inf or out-of-range values", STATUS_EFORMAT)
    return DB(p, payload, digest=digest)


# --- single sectors, for tests and the reference check -------------------------------


def sample(params, index: int, out_density):
    p = _Params(check_params(params))
    if not 0 <= index <= 0xFFFFFFFF:
        raise ValueError("index must fit in 32 bits")
    density, sigma = tracer.sample_sector(p, index)
    out_density[...] = density
    return sigma, tuple(float(np.float32(t)) for t in tracer.features(density))


def features_of(density):
    d = np.asarray(density, np.float64)
    bad = np.flatnonzero(~(np.isfinite(d) & (d >= 0)))
    if bad.size:
        raise ValueError(f"density[{bad[0]}] = {d.flat[bad[0]]:g} is not a finite value >= 0")
    return tuple(float(np.float32(t)) for t in tracer.features(d))


def trace(params, density, sigma_mean, phi_v, phi_l, out_e, out_alpha):
    e, a = tracer.trace_record(_Params(check_params(params)), np.asarray(density, np.float64), sigma_mean, phi_v, phi_l)
    out_e[...] = e
    out_alpha[...] = a


def fibre_bake(n_theta: int, n_u: int, n_phi: int, n_h: int, ior: float, radial_roughness: float, threads: int = 0):
    """The fibre's azimuthal table in numpy: hrir.fibre.azimuthal_table, the definition itself."""
    return fibre.azimuthal_table(ior, radial_roughness, (n_theta, n_u, n_phi, n_h))
