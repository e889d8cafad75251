"""The HRIR-DB's Python face: parameters, build, load, look-up (NOTES §4–6);
hrir/db_cache.py keeps DBs in a cache folder.

It reaches the native extension through hrir/native.py. Arrays in and out are
numpy; the native side checks every shape and value again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import native

FORMAT_VERSION = native.FORMAT_VERSION
LOOKUP_MODES = {"nearest": native.LOOKUP_NEAREST, "blend": native.LOOKUP_BLEND}
_DEFAULTS = native.default_params()


class DBError(Exception):
    """Anything that went wrong with an HRIR-DB."""


class DBFileError(DBError, ValueError):
    """A file that is not a usable HRIR-DB; `reason` says why in one word."""

    reason = "corrupt"


class NotADatabase(DBFileError):
    reason = "not-a-database"


class TruncatedDatabase(DBFileError):
    reason = "truncated"


class CorruptDatabase(DBFileError):
    reason = "corrupt"


class WrongVersion(DBFileError):
    reason = "version"


class WrongEndian(DBFileError):
    reason = "endian"


class BuildCancelled(DBError):
    """The user (or a progress callback) stopped a build; nothing was written."""


# native status code -> exception
_FILE_ERRORS = {
    native.FILE_STATUS["EFORMAT"]: CorruptDatabase,
    native.FILE_STATUS["ECHECKSUM"]: CorruptDatabase,
    native.FILE_STATUS["EVERSION"]: WrongVersion,
    native.FILE_STATUS["EENDIAN"]: WrongEndian,
    native.FILE_STATUS["ETRUNCATED"]: TruncatedDatabase,
    native.FILE_STATUS["ENOTDB"]: NotADatabase,
}


def _file_error(exc: Exception) -> DBFileError:
    message, code = exc.args
    return _FILE_ERRORS.get(code, CorruptDatabase)(message)


@dataclasses.dataclass(frozen=True)
class DBParams:
    """Every build parameter of an HRIR-DB; its content hash names the cache file.

    `smooth_ratio` defaults to 6, not the paper's empirical 1.5 (NOTES §5): a
    record drawn from a random sector with the right τ puts its strands' detail
    where the groom's strands are not, and wider smoothing keeps the density
    and drops that misplaced detail. Against the exact reference
    (bench/bench_study.py, two grooms x six views and lights) 6 was +1.4 dB
    PSNR, +0.006 SSIM and a lower FLIP at no on-line cost."""

    grid: int = _DEFAULTS["grid"]
    pixels: int = _DEFAULTS["pixels"]
    samples: int = _DEFAULTS["samples"]
    view_bins: int = _DEFAULTS["view_bins"]
    light_bins: int = _DEFAULTS["light_bins"]
    max_strands: int = _DEFAULTS["max_strands"]
    seed: int = _DEFAULTS["seed"]
    sigma_min: float = _DEFAULTS["sigma_min"]
    sigma_max: float = _DEFAULTS["sigma_max"]
    c_alpha: float = _DEFAULTS["c_alpha"]
    k_diffuse: float = _DEFAULTS["k_diffuse"]
    k_specular: float = _DEFAULTS["k_specular"]
    phong_exponent: float = _DEFAULTS["phong_exponent"]
    epsilon: float = _DEFAULTS["epsilon"]
    smooth_ratio: float = _DEFAULTS["smooth_ratio"]

    def __post_init__(self):
        # Normalize types so that equal settings hash equally (16 == 16.0).
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "int":
                if isinstance(value, float) and not value.is_integer():
                    raise ValueError(f"DB parameter {f.name} = {value!r} must be a whole number")
                object.__setattr__(self, f.name, int(value))
            else:
                object.__setattr__(self, f.name, float(value))
        native.check_params(self.as_dict())

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def content_hash(self) -> str:
        """A stable key of these parameters and the file format: the cache file's name."""
        text = json.dumps({"format": FORMAT_VERSION, **self.as_dict()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def record_bytes(self) -> int:
        """Size of the file these parameters make, in bytes (exact)."""
        return native.file_bytes(self.as_dict())

    def replace(self, **changes) -> DBParams:
        return dataclasses.replace(self, **changes)


def _wrap_native(call):
    try:
        return call()
    except native.FormatError as exc:
        raise _file_error(exc) from None
    except native.Cancelled as exc:
        raise BuildCancelled(str(exc.args[0])) from None


class HRIRDB:
    """A built or loaded database: records indexed by (τ, φ_v, φ_l)."""

    def __init__(self, native, path: Path | None = None):
        self._native = native
        self.params = DBParams(**native.params())
        self.path = path

    @property
    def checksum(self) -> int:
        return self._native.info()["checksum"]

    @property
    def handle(self):
        """The extension's DB object, for hrir.native's entries that read it (the update)."""
        return self._native

    @property
    def build_steps(self) -> int:
        """Ray steps of the build (0 for a loaded DB), counted per record."""
        return self._native.info()["build_steps"]

    def features(self) -> np.ndarray:
        out = np.empty((self.params.samples, 3), np.float32)
        self._native.copy_features(out)
        return out

    def feature_weights(self) -> np.ndarray:
        out = np.empty(3, np.float32)
        self._native.copy_weights(out)
        return out

    def sigma(self) -> np.ndarray:
        out = np.empty(self.params.samples, np.float32)
        self._native.copy_sigma(out)
        return out

    def records(self) -> np.ndarray:
        """A copy of all records: samples x view_bins x light_bins x 2 (e, alpha) x pixels."""
        p = self.params
        out = np.empty((p.samples, p.view_bins, p.light_bins, 2, p.pixels), np.float32)
        self._native.copy_records(out)
        return out

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (temporary name, then rename); returns the path."""
        self._native.save(os.fspath(path))
        return Path(path)

    def nearest(self, tau, threads: int = 0) -> np.ndarray:
        """Index of the nearest sample for each τ (n x 3); exact, ties to the lower index."""
        tau = _queries(tau)
        out = np.empty(len(tau), np.int64)
        self._native.nearest(tau, out, threads)
        return out

    def lookup(self, tau, phi_v, phi_l, mode: str = "blend", threads: int = 0):
        """Records for n queries: (e, alpha), each n x pixels float32.

        `mode` "nearest" takes the nearest sample and angle bins; "blend" mixes
        the 4 nearest samples (inverse square distance) and the two nearest
        bins of each angle (linear), which is smooth in all five inputs.
        """
        if mode not in LOOKUP_MODES:
            raise ValueError(f"mode must be one of {sorted(LOOKUP_MODES)}, not {mode!r}")
        tau = _queries(tau)
        n = len(tau)
        phi_v = np.ascontiguousarray(np.broadcast_to(np.asarray(phi_v, np.float32), (n,)))
        phi_l = np.ascontiguousarray(np.broadcast_to(np.asarray(phi_l, np.float32), (n,)))
        e = np.empty((n, self.params.pixels), np.float32)
        a = np.empty((n, self.params.pixels), np.float32)
        self._native.lookup(tau, phi_v, phi_l, e, a, LOOKUP_MODES[mode], threads)
        return e, a

    def neighbours(self, tau, threads: int = 0):
        """The blend look-up's nearest samples of n queries and their weights:
        (ids n x 4 int64, -1 where the DB has fewer samples; weights n x 4
        float64). Unchanged hair keeps its τ: find these once, blend many times."""
        tau = _queries(tau)
        ids = np.empty((len(tau), 4), np.int64)
        weights = np.empty((len(tau), 4), np.float64)
        self._native.neighbours(tau, ids, weights, threads)
        return ids, weights

    def blend(self, ids, weights, phi_v, phi_l, threads: int = 0):
        """Records from neighbours (see `neighbours`) at these angles: the same
        values as lookup(tau, phi_v, phi_l, "blend")."""
        ids = np.ascontiguousarray(ids, np.int64)
        weights = np.ascontiguousarray(weights, np.float64)
        n = len(ids)
        phi_v = np.ascontiguousarray(np.broadcast_to(np.asarray(phi_v, np.float32), (n,)))
        phi_l = np.ascontiguousarray(np.broadcast_to(np.asarray(phi_l, np.float32), (n,)))
        e = np.empty((n, self.params.pixels), np.float32)
        a = np.empty((n, self.params.pixels), np.float32)
        self._native.blend(ids, weights, phi_v, phi_l, e, a, threads)
        return e, a


def _queries(tau) -> np.ndarray:
    tau = np.ascontiguousarray(tau, dtype=np.float32)
    if tau.ndim == 1:
        tau = tau.reshape(1, -1)
    if tau.ndim != 2 or tau.shape[1] != 3:
        raise ValueError(f"tau must be n x 3, not {tau.shape}")
    return tau


def build(
    params: DBParams | None = None,
    progress: Callable[[int, int], object] | None = None,
    threads: int = 0,
) -> HRIRDB:
    """Trace a new DB on `threads` threads (0: all cores).

    `progress(done, total)` is called from this thread between chunks; a
    truthy return or an exception (KeyboardInterrupt included) cancels, and
    BuildCancelled (or that exception) is raised.
    """
    params = params or DBParams()
    return HRIRDB(_wrap_native(lambda: native.build_db(params.as_dict(), threads, progress)))


def load(path: str | os.PathLike) -> HRIRDB:
    """Read a DB file into memory and verify it; a bad one raises a DBFileError
    subclass naming the problem. Later changes to the file do not reach it."""
    path = Path(path)
    return HRIRDB(_wrap_native(lambda: native.load_db(os.fspath(path))), path)


def save(db: HRIRDB, path: str | os.PathLike) -> Path:
    return db.save(path)


# Ray steps a core marches per second, and the share of the P x G steps per record
# that rays take before leaving a sector or stopping opaque: the `db_build`
# benchmark on the project's 2-core machine (bench/results/db_build.json).
STEPS_PER_CORE_SECOND = 9.0e7
STEP_SHARE = 0.8


# Without the native library (hrir/fallback.py, one thread): a cost a sector and
# a throughput, fitted to `bench fallback`'s draft (0.89 s) and default (6.7 s) builds.
FALLBACK_SECONDS_PER_SAMPLE = 2.6e-3
FALLBACK_STEPS_PER_SECOND = 1.26e7


def estimate_seconds(params: DBParams, cores: int | None = None, fallback: bool | None = None) -> float:
    """A build time estimate before building, from the benchmarks' throughput
    (the fallback's where the native library did not load)."""
    steps = params.samples * params.view_bins * params.light_bins * params.pixels * params.grid * STEP_SHARE
    if not native.AVAILABLE if fallback is None else fallback:
        return params.samples * FALLBACK_SECONDS_PER_SAMPLE + steps / FALLBACK_STEPS_PER_SECOND
    return steps / (STEPS_PER_CORE_SECOND * max(1, cores or os.cpu_count() or 1))


# Named resolutions (`python -m satf_hair bake-db --preset NAME`, the panel's preset).
PRESETS = {
    "draft": DBParams(samples=300, view_bins=8, light_bins=8, pixels=8, grid=12),
    "default": DBParams(),
    "high": DBParams(samples=2000, view_bins=24, light_bins=24, pixels=16, grid=16),
}


def preset(name: str) -> DBParams:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown DB preset {name!r}; known: {', '.join(PRESETS)}") from None


# Native sampling and tracing of single sectors, for tests and the reference check.
def sample(params: DBParams, index: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Random sector `index` of the DB: density (G x G), mean strand width, τ."""
    out = np.empty((params.grid, params.grid), np.float64)
    sigma, tau = native.sample_sector(params.as_dict(), index, out)
    return out, sigma, np.array(tau)


def features_of(density) -> np.ndarray:
    """τ of a G x G density grid, by the native code."""
    return np.array(native.features_of(np.ascontiguousarray(density, np.float64)))


def trace(params: DBParams, density, sigma_mean: float, phi_v: float, phi_l: float):
    """One record of any density grid, by the native tracer: (e, alpha)."""
    e = np.empty(params.pixels, np.float32)
    a = np.empty(params.pixels, np.float32)
    native.trace(params.as_dict(), np.ascontiguousarray(density, np.float64), sigma_mean, phi_v, phi_l, e, a)
    return e, a
