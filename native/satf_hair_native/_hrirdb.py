"""The binding of the native HRIR-DB library (native/src), through ctypes.

The library is a plain shared library per platform (libsatf_hrirdb.so,
libsatf_hrirdb.dylib, satf_hrirdb.dll): no Python headers or import library are
needed to build it, and this one module serves every platform and Python
version. The structs it mirrors and the constants it uses are checked against
the library's own (hrirdb_abi_offset, hrirdb_abi_constant) when it is opened,
so a library of another layout is refused by name instead of misread.

Arrays cross as numpy arrays (or any buffer): C-contiguous, of the named
dtype, output arrays writable, every shape checked here; ctypes releases the
GIL for the call. Errors: ValueError for bad arguments, OSError for the file
system, FormatError (a ValueError, the native status code as args[1]) for a
bad DB file, Cancelled when a progress callback stops a build.
"""

from __future__ import annotations

import ctypes as ct
import os
import sys
from pathlib import Path

import numpy as np

LIBRARY = {"win32": "satf_hrirdb.dll", "darwin": "libsatf_hrirdb.dylib"}.get(sys.platform, "libsatf_hrirdb.so")


class LibraryError(ImportError):
    """The native library is missing, cannot be opened here, or is of another layout."""


def _open(path: Path) -> ct.CDLL:
    if not path.is_file():
        raise LibraryError(f"the native library {path.name} is not installed (looked in {path.parent})")
    try:
        return ct.CDLL(os.fspath(path))
    except OSError as exc:
        raise LibraryError(f"the native library {path} cannot be opened: {exc}") from exc


_lib = _open(Path(os.environ.get("SATF_HAIR_NATIVE_LIBRARY") or Path(__file__).with_name(LIBRARY)))

_lib.hrirdb_abi_offset.argtypes = [ct.c_char_p, ct.c_char_p]
_lib.hrirdb_abi_offset.restype = ct.c_size_t
_lib.hrirdb_abi_constant.argtypes = [ct.c_char_p, ct.POINTER(ct.c_longlong)]
_lib.hrirdb_abi_constant.restype = ct.c_int


def _constant(name: str) -> int:
    value = ct.c_longlong()
    if not _lib.hrirdb_abi_constant(name.encode(), ct.byref(value)):
        raise LibraryError(f"the native library does not know the constant {name}: another version")
    return value.value


FORMAT_VERSION = _constant("HRIRDB_FORMAT_VERSION")
KMAX = _constant("HRIRDB_KMAX")
MAX_LIGHTS = _constant("SATF_UPDATE_MAX_LIGHTS")
_EINVAL, _ENOMEM, _EIO, _ECANCELLED, _ESTATE = (
    _constant(f"HRIRDB_{n}") for n in ("EINVAL", "ENOMEM", "EIO", "ECANCELLED", "ESTATE")
)
STATUS_EFORMAT, STATUS_EVERSION, STATUS_EENDIAN, STATUS_ETRUNCATED, STATUS_ECHECKSUM, STATUS_ENOTDB = (
    _constant(f"HRIRDB_{n}") for n in ("EFORMAT", "EVERSION", "EENDIAN", "ETRUNCATED", "ECHECKSUM", "ENOTDB")
)
LOOKUP_NEAREST = _constant("HRIRDB_LOOKUP_NEAREST")
LOOKUP_BLEND = _constant("HRIRDB_LOOKUP_BLEND")
_SHADOW_NONE = _constant("SATF_SHADOW_NONE")
_LIGHT_AREA = _constant("SATF_LIGHT_AREA")

_P = ct.c_void_p
_D3 = ct.c_double * 3


class Error(ct.Structure):
    _fields_ = [("code", ct.c_int), ("message", ct.c_char * 256)]


# hrirdb_params in its struct order, with each field's kind: u uint32, U uint64, d double
_PARAMS = (
    ("grid", "u"),
    ("pixels", "u"),
    ("samples", "u"),
    ("view_bins", "u"),
    ("light_bins", "u"),
    ("max_strands", "u"),
    ("seed", "U"),
    ("sigma_min", "d"),
    ("sigma_max", "d"),
    ("c_alpha", "d"),
    ("k_diffuse", "d"),
    ("k_specular", "d"),
    ("phong_exponent", "d"),
    ("epsilon", "d"),
    ("smooth_ratio", "d"),
)
PARAM_FIELDS = tuple(name for name, _ in _PARAMS)
_CTYPE = {"u": ct.c_uint32, "U": ct.c_uint64, "d": ct.c_double}


class Params(ct.Structure):
    _fields_ = [(name, _CTYPE[kind]) for name, kind in _PARAMS]


class Source(ct.Structure):
    _fields_ = [("from_point", ct.c_int), ("at", _D3)]


class Update(ct.Structure):
    _fields_ = [
        *[(n, ct.c_uint32) for n in ("clusters", "sections", "layers", "sectors")],
        *[(n, _P) for n in ("centres", "e_s", "e_t", "sector_ids", "sector_w", "mean_ids", "mean_w")],
        *[(n, _P) for n in ("dtau2", "texel", "skip", "hidden", "level", "mesh_level")],
        ("map_width", ct.c_int64),
        ("map_height", ct.c_int64),
        ("camera", Source),
        ("lights", Source * MAX_LIGHTS),
        ("n_lights", ct.c_int),
        ("kappa", ct.c_double),
        ("lit", _P * MAX_LIGHTS),
        ("light_phi", _P * MAX_LIGHTS),
        ("world_lit", _P),
        ("shadow_form", ct.c_int),
        ("k_shadow", ct.c_double),
        ("threads", ct.c_int),
    ]


class UpdateMaps(ct.Structure):
    _fields_ = [
        ("stride", ct.c_int64),
        ("whole_texels", ct.c_int64),
        ("alpha", _P),
        ("reflectance", _P * MAX_LIGHTS),
        ("shadow", _P),
        ("world", _P),
        ("uniform", _P),
        ("lookups", ct.c_uint64),
    ]


class Light(ct.Structure):
    _fields_ = [
        ("kind", ct.c_int),
        ("shadow", ct.c_int),
        ("position", _D3),
        ("direction", _D3),
        ("colour", _D3),
        *[(n, ct.c_double) for n in ("strength", "spot_edge", "cutoff", "spot_smooth", "area")],
    ]


class Frame(ct.Structure):
    _fields_ = [
        *[(n, _D3) for n in ("position", "forward", "right", "up")],
        ("scale", ct.c_double),
        *[(n, ct.c_int) for n in ("ortho", "width", "height", "samples", "two_sided", "threads")],
        ("lobe_v", ct.c_double * 4),
        ("offset", ct.c_double),
        ("tint", _D3),
        ("background", _D3),
    ]


class FrameInputs(ct.Structure):
    _fields_ = [
        *[(n, _P) for n in ("positions", "tangents", "normals")],
        ("n_vertices", ct.c_size_t),
        *[(n, _P) for n in ("faces", "uv", "spread")],
        ("n_faces", ct.c_size_t),
        *[(n, _P) for n in ("alpha", "shadow", "reflectance")],
        ("map_width", ct.c_int),
        ("map_height", ct.c_int),
        ("lights", _P),
        ("n_lights", ct.c_int),
        ("world", _P),
        ("world_map", _P),
        *[(n, _P) for n in ("fibre_terms", "fibre_albedo")],
        *[(n, ct.c_int) for n in ("fibre_theta", "fibre_phi")],
    ]


class ShadowGrid(ct.Structure):
    _fields_ = [
        ("origin", _D3),
        ("basis", _D3 * 3),
        *[(n, ct.c_double) for n in ("half", "h", "volume")],
        ("cells", ct.c_int),
    ]


MIRRORED = {
    "hrirdb_error": Error,
    "hrirdb_params": Params,
    "satf_update_source": Source,
    "satf_update": Update,
    "satf_update_maps": UpdateMaps,
    "satf_light": Light,
    "satf_frame": Frame,
    "satf_frame_inputs": FrameInputs,
    "satf_global_shadow_grid": ShadowGrid,
}


def layout_mismatches() -> list[str]:
    """Where a mirrored struct differs from the library's: empty when they agree."""
    bad = []
    for cname, struct in MIRRORED.items():
        for field, want in (("", ct.sizeof(struct)), *((f[0], getattr(struct, f[0]).offset) for f in struct._fields_)):
            got = _lib.hrirdb_abi_offset(cname.encode(), field.encode())
            if got != want:
                bad.append(f"{cname}.{field or 'sizeof'}: library {got}, binding {want}")
    return bad


if _mismatch := layout_mismatches():
    raise LibraryError("the native library's structs differ from this binding's: " + "; ".join(_mismatch[:3]))

_PROGRESS = ct.CFUNCTYPE(ct.c_int, ct.c_uint64, ct.c_uint64, ct.c_void_p)
_PE = ct.POINTER(Error)
_SIGNATURES = {
    "hrirdb_params_default": (None, [ct.POINTER(Params)]),
    "hrirdb_params_check": (ct.c_int, [ct.POINTER(Params), _PE]),
    "hrirdb_new": (ct.c_int, [ct.POINTER(Params), ct.POINTER(_P), _PE]),
    "hrirdb_build": (ct.c_int, [_P, ct.c_int, _PROGRESS, _P, _PE]),
    "hrirdb_load": (ct.c_int, [ct.c_char_p, ct.POINTER(_P), _PE]),
    "hrirdb_save": (ct.c_int, [_P, ct.c_char_p, _PE]),
    "hrirdb_release": (None, [_P]),
    "hrirdb_get_params": (ct.POINTER(Params), [_P]),
    "hrirdb_features": (_P, [_P]),
    "hrirdb_feature_weights": (_P, [_P]),
    "hrirdb_sigma": (_P, [_P]),
    "hrirdb_records": (_P, [_P]),
    "hrirdb_checksum": (ct.c_uint64, [_P]),
    "hrirdb_build_steps": (ct.c_uint64, [_P]),
    "hrirdb_file_bytes": (ct.c_size_t, [ct.POINTER(Params)]),
    "hrirdb_nearest": (ct.c_int, [_P, ct.c_size_t, _P, ct.c_int, _P, _PE]),
    "hrirdb_lookup": (ct.c_int, [_P, ct.c_size_t, _P, _P, _P, ct.c_int, ct.c_int, _P, _P, _PE]),
    "hrirdb_neighbours": (ct.c_int, [_P, ct.c_size_t, _P, ct.c_int, _P, _P, _PE]),
    "hrirdb_blend": (ct.c_int, [_P, ct.c_size_t, _P, _P, _P, _P, ct.c_int, _P, _P, _PE]),
    "hrirdb_sample": (ct.c_int, [ct.POINTER(Params), ct.c_uint32, _P, ct.POINTER(ct.c_double), ct.c_float * 3, _PE]),
    "hrirdb_features_of": (ct.c_int, [ct.c_uint32, _P, ct.c_float * 3, _PE]),
    "hrirdb_trace": (ct.c_int, [ct.POINTER(Params), _P, ct.c_double, ct.c_double, ct.c_double, _P, _P, _PE]),
    "satf_update_run": (ct.c_int, [_P, ct.POINTER(Update), ct.POINTER(UpdateMaps), _PE]),
    "satf_frame_render": (ct.c_int, [ct.POINTER(Frame), ct.POINTER(FrameInputs), _P, _PE]),
    "satf_fibre_bake": (
        ct.c_int,
        [ct.c_int, ct.c_int, ct.c_int, ct.c_int, ct.c_double, ct.c_double, ct.c_int, _P, _PE],
    ),
    "satf_global_shadow_depth": (ct.c_int, [ct.POINTER(ShadowGrid), _P, _P, ct.c_size_t, ct.c_int, _P, _PE]),
    "satf_hidden_depth": (ct.c_int, [_P, _P, ct.c_size_t, ct.c_int, ct.c_int, ct.c_int, _P, _PE]),
    "satf_update_azimuths": (ct.c_int, [ct.POINTER(Source), _P, _P, _P, ct.c_uint64, ct.c_int, _P, _PE]),
}
ENTRY_POINTS = ("hrirdb_abi_offset", "hrirdb_abi_constant", *_SIGNATURES)
for _name, (_res, _args) in _SIGNATURES.items():
    _fn = getattr(_lib, _name)
    _fn.restype, _fn.argtypes = _res, _args


class FormatError(ValueError):
    """A file that is not a usable HRIR-DB; args = (message, native status)."""


class Cancelled(Exception):
    """A build stopped by its progress callback."""


def _raise(err: Error):
    message = err.message.decode("utf-8", "replace")
    code = err.code
    if code == _ENOMEM:
        raise MemoryError(message)
    kind = {_EINVAL: ValueError, _EIO: OSError, _ECANCELLED: Cancelled, _ESTATE: RuntimeError}.get(code)
    if kind is not None:
        raise kind(message)
    raise FormatError(message, code)


def _call(fn, *args):
    """fn(*args, &err), raising what its status says."""
    err = Error()
    if fn(*args, ct.byref(err)):
        _raise(err)


# --- parameters ---------------------------------------------------------------


def _params_to_dict(p: Params) -> dict:
    return {name: getattr(p, name) for name in PARAM_FIELDS}


def _params_from_dict(d) -> Params:
    """Defaults, overridden by the dict's entries; unknown keys are an error."""
    p = Params()
    _lib.hrirdb_params_default(ct.byref(p))
    if d is None:
        return p
    if not isinstance(d, dict):
        raise TypeError("params must be a dict")
    kinds = dict(_PARAMS)
    for key, value in d.items():
        if not isinstance(key, str):
            raise ValueError("params keys must be strings")
        if key not in kinds:
            raise ValueError(f"unknown DB parameter {key!r}")
        if kinds[key] == "d":
            setattr(p, key, float(value))
            continue
        if not isinstance(value, int):
            raise ValueError(f"DB parameter {key} must be an int")
        if value < 0 or value >= (1 << (32 if kinds[key] == "u" else 64)):
            raise ValueError(f"DB parameter {key} = {value!r} is out of range")
        setattr(p, key, value)
    return p


def _valid_params(d) -> Params:
    p = _params_from_dict(d)
    _call(_lib.hrirdb_params_check, ct.byref(p))
    return p


def default_params() -> dict:
    """The default build parameters."""
    return _params_to_dict(_params_from_dict(None))


def check_params(d) -> dict:
    """Validate; returns the full dict."""
    return _params_to_dict(_valid_params(d))


def file_bytes(d) -> int:
    """The size of the file these parameters make."""
    return _lib.hrirdb_file_bytes(ct.byref(_valid_params(d)))


# --- arrays -------------------------------------------------------------------

_DTYPES = {
    "f": np.dtype(np.float32),
    "d": np.dtype(np.float64),
    "q": np.dtype(np.int64),
    "i": np.dtype(np.int32),
    "B": np.dtype(np.uint8),
}
_DTYPE_NAMES = {"f": "float32", "d": "float64", "q": "int64", "i": "int32", "B": "uint8"}


def _buffer(obj, name: str, kind: str, writable: bool) -> np.ndarray:
    """obj as an array without a copy: C-contiguous, of `kind`, writable if asked."""
    w = " writable" if writable else ""
    if isinstance(obj, np.ndarray):
        a = obj
    else:
        try:
            a = np.asarray(memoryview(obj))
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a C-contiguous{w} array") from None
    if not a.flags.c_contiguous or (writable and not a.flags.writeable):
        raise ValueError(f"{name} must be a C-contiguous{w} array")
    if a.dtype != _DTYPES[kind]:
        raise ValueError(f"{name} must hold {_DTYPE_NAMES[kind]}, not format '{a.dtype.char}'")
    return a


def _array(obj, name: str, kind: str, writable: bool, shape: tuple) -> np.ndarray:
    """_buffer with len(shape) dimensions; shape[i] < 0 means any."""
    a = _buffer(obj, name, kind, writable)
    if a.ndim != len(shape):
        raise ValueError(f"{name} must have {len(shape)} dimensions, not {a.ndim}")
    for i, (got, want) in enumerate(zip(a.shape, shape, strict=True)):
        if want >= 0 and got != want:
            raise ValueError(f"{name} has {got} along axis {i}; expected {want}")
    return a


def _flat(obj, name: str, kind: str, writable: bool, n: int) -> np.ndarray:
    """_buffer of exactly n elements, any shape."""
    a = _buffer(obj, name, kind, writable)
    if a.size != n:
        raise ValueError(f"{name} holds {a.size} elements; expected {n}")
    return a


def _finite(a: np.ndarray, name: str):
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ValueError(f"{name} holds NaN or Inf (element {bad[0]})")


def _ptr(a: np.ndarray | None) -> int | None:
    return None if a is None else a.ctypes.data


# --- the DB -------------------------------------------------------------------


class DB:
    """A built or loaded HRIR-DB (made by build() or load())."""

    __slots__ = ("__weakref__", "_h", "_p")

    def __init__(self, handle: int):
        self._h = handle
        self._p = _lib.hrirdb_get_params(handle).contents

    def __del__(self, _release=_lib.hrirdb_release):  # bound now: module globals may be gone at exit
        h, self._h = getattr(self, "_h", None), None
        if h:
            _release(h)

    def params(self) -> dict:
        """The build parameters as a dict."""
        return _params_to_dict(self._p)

    def info(self) -> dict:
        """checksum and build_steps."""
        return {"checksum": _lib.hrirdb_checksum(self._h), "build_steps": _lib.hrirdb_build_steps(self._h)}

    def save(self, path) -> None:
        """save(path): write atomically (temporary name, rename)."""
        _call(_lib.hrirdb_save, self._h, os.fsencode(path))

    def _copy_out(self, out, which: int):
        p = self._p
        shapes = ((p.samples, 3), (p.samples,), (p.samples, p.view_bins, p.light_bins, 2, p.pixels), (3,))
        getters = (_lib.hrirdb_features, _lib.hrirdb_sigma, _lib.hrirdb_records, _lib.hrirdb_feature_weights)
        names = ("features", "sigma", "records", "weights")
        a = _array(out, names[which], "f", True, shapes[which])
        ct.memmove(a.ctypes.data, getters[which](self._h), a.nbytes)

    def copy_features(self, out):
        """copy_features(out f32[S,3])"""
        self._copy_out(out, 0)

    def copy_sigma(self, out):
        """copy_sigma(out f32[S])"""
        self._copy_out(out, 1)

    def copy_records(self, out):
        """copy_records(out f32[S,V,L,2,P])"""
        self._copy_out(out, 2)

    def copy_weights(self, out):
        """copy_weights(out f32[3])"""
        self._copy_out(out, 3)

    def nearest(self, tau, out, threads: int = 0):
        """nearest(tau f32[n,3], out i64[n], threads=0)"""
        t = _array(tau, "tau", "f", False, (-1, 3))
        o = _array(out, "out", "q", True, (t.shape[0],))
        _finite(t, "tau")
        _call(_lib.hrirdb_nearest, self._h, t.shape[0], _ptr(t), threads, _ptr(o))

    def lookup(self, tau, phi_v, phi_l, out_e, out_alpha, mode: int = 0, threads: int = 0):
        """lookup(tau, phi_v, phi_l, out_e, out_alpha, mode=0, threads=0)"""
        t = _array(tau, "tau", "f", False, (-1, 3))
        n, pixels = t.shape[0], self._p.pixels
        v = _array(phi_v, "phi_v", "f", False, (n,))
        lt = _array(phi_l, "phi_l", "f", False, (n,))
        e = _array(out_e, "out_e", "f", True, (n, pixels))
        a = _array(out_alpha, "out_alpha", "f", True, (n, pixels))
        for x, name in ((t, "tau"), (v, "phi_v"), (lt, "phi_l")):
            _finite(x, name)
        _call(_lib.hrirdb_lookup, self._h, n, _ptr(t), _ptr(v), _ptr(lt), mode, threads, _ptr(e), _ptr(a))

    def neighbours(self, tau, out_ids, out_weights, threads: int = 0):
        """neighbours(tau f32[n,3], out_ids i64[n,4], out_weights f64[n,4], threads=0)"""
        t = _array(tau, "tau", "f", False, (-1, 3))
        n = t.shape[0]
        ids = _array(out_ids, "out_ids", "q", True, (n, KMAX))
        w = _array(out_weights, "out_weights", "d", True, (n, KMAX))
        _finite(t, "tau")
        _call(_lib.hrirdb_neighbours, self._h, n, _ptr(t), threads, _ptr(ids), _ptr(w))

    def blend(self, ids, weights, phi_v, phi_l, out_e, out_alpha, threads: int = 0):
        """blend(ids i64[n,4], weights f64[n,4], phi_v, phi_l, out_e, out_alpha, threads=0)"""
        i = _array(ids, "ids", "q", False, (-1, KMAX))
        n, pixels = i.shape[0], self._p.pixels
        w = _array(weights, "weights", "d", False, (n, KMAX))
        v = _array(phi_v, "phi_v", "f", False, (n,))
        lt = _array(phi_l, "phi_l", "f", False, (n,))
        e = _array(out_e, "out_e", "f", True, (n, pixels))
        a = _array(out_alpha, "out_alpha", "f", True, (n, pixels))
        _call(_lib.hrirdb_blend, self._h, n, _ptr(i), _ptr(w), _ptr(v), _ptr(lt), threads, _ptr(e), _ptr(a))

    def update(self, *args, **named) -> int:
        """update(**named arrays and settings) -> lookups: the on-line maps (update.h)."""
        if args or not named:
            raise TypeError("update takes keyword arguments only")
        return _update(self._h, named)


# The update's arrays by keyword: kind, what each element is per ('s' sector,
# 'h' HSV, 'c' cluster, 'r' ring: cluster x section, 'm' texel of the atlas), elements
# each, whether written, whether it may be None or left out; where it goes is its
# name in Update or UpdateMaps.
_UPDATE_ARRAYS = {
    "centres": ("d", "s", 3, False, False),
    "e_s": ("d", "s", 3, False, False),
    "e_t": ("d", "s", 3, False, False),
    "sector_ids": ("i", "s", KMAX, False, False),
    "sector_w": ("d", "s", KMAX, False, False),
    "mean_ids": ("i", "h", KMAX, False, False),
    "mean_w": ("d", "h", KMAX, False, False),
    "dtau2": ("d", "h", 1, False, False),
    "texel": ("q", "h", 1, False, False),
    "world_lit": ("d", "s", 1, False, True),
    "skip": ("B", "c", 1, False, True),
    "hidden": ("B", "r", 1, False, True),
    "level": ("B", "c", 1, False, True),
    "mesh_level": ("B", "c", 1, False, True),
    "alpha": ("f", "m", 1, True, False),
    "shadow": ("f", "m", 1, True, True),
    "world": ("f", "m", 1, True, True),
    "uniform": ("B", "h", 1, True, True),
}
_UPDATE_SETTINGS = {"layout", "map_size", "camera", "lights", "lit", "light_phi", "reflectance", "stride"}
_UPDATE_SETTINGS |= {"kappa", "k_shadow", "shadow_form", "threads", "whole_texels"}


def _source(value, name: str, into: Source):
    try:
        from_point, at = value
        x, y, z = (float(c) for c in at)
        into.from_point = int(from_point)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be (from_point, (x, y, z))") from None
    into.at[:] = (x, y, z)


def _map(obj, name: str, texels: int, stride: int, held: list) -> int:
    """An output map: a float32 array of the texels (stride 1), or (array, channel)
    with `stride` floats a texel (an RGBA image's pixels); the address of its channel."""
    channel = 0
    if isinstance(obj, tuple):
        ok = len(obj) == 2 and isinstance(obj[1], int) and 0 <= obj[1] < stride
        if not ok:
            raise ValueError(f"{name} must be an array or (array, channel) with channel in 0..{stride - 1}")
        obj, channel = obj
    elif stride != 1:
        raise ValueError(f"{name}: with stride {stride} give (array, channel)")
    a = _flat(obj, name, "f", True, texels * stride)
    held.append(a)
    return a.ctypes.data + 4 * channel


def _int(value, name: str, low: int, high: int, what: str) -> int:
    x = int(value) if isinstance(value, int) else value.__index__()
    if not low <= x <= high:
        raise ValueError(what.format(name=name, x=x))
    return x


def _update(handle, named: dict) -> int:
    u, out = Update(), UpdateMaps()
    out.stride = 1
    u.shadow_form = _SHADOW_NONE
    for key in named:
        if key not in _UPDATE_ARRAYS and key not in _UPDATE_SETTINGS:
            raise TypeError(f"update got an unknown argument {key!r}")
    if not {"layout", "map_size", "camera", "lights", "reflectance"} <= named.keys():
        raise TypeError("update needs layout, map_size, camera, lights and reflectance")
    try:
        u.clusters, u.sections, u.layers, u.sectors = (int(x) for x in named["layout"])
    except (TypeError, ValueError, OverflowError):
        raise ValueError("layout must be (clusters, sections, layers, sectors)") from None
    try:
        u.map_width, u.map_height = (int(x) for x in named["map_size"])
    except (TypeError, ValueError, OverflowError):
        raise ValueError("map_size must be (width, height)") from None
    _source(named["camera"], "camera", u.camera)
    if "stride" in named:
        out.stride = _int(named["stride"], "stride", 1, 4, "stride = {x}: 1 (one map an array) to 4 (RGBA images)")
    out.whole_texels = bool(named.get("whole_texels", False))
    u.kappa = float(named.get("kappa", 0.0))
    u.k_shadow = float(named.get("k_shadow", 0.0))
    for name in ("shadow_form", "threads"):
        if name in named:
            setattr(u, name, _int(named[name], name, -1, 256, "{name} = {x} is out of range"))
    lights, refl, lit = named["lights"], named["reflectance"], named.get("lit")
    phis = named.get("light_phi")
    if (
        not isinstance(lights, list)
        or len(lights) > MAX_LIGHTS
        or not isinstance(refl, list)
        or len(refl) != len(lights)
        or any(x is not None and (not isinstance(x, list) or len(x) != len(lights)) for x in (lit, phis))
    ):
        raise ValueError(
            f"lights, lit, light_phi and reflectance must be lists of one entry a light (at most {MAX_LIGHTS})"
        )
    u.n_lights = len(lights)
    for i, light in enumerate(lights):
        _source(light, "a light", u.lights[i])
    sectors = u.clusters * u.sections * u.layers * u.sectors
    hsvs = u.clusters * (u.sections - 1) * u.layers * u.sectors if u.sections else 0
    if u.map_width < 0 or u.map_height < 0 or u.map_width * u.map_height >= 1 << 62:
        raise ValueError("map_size is negative or too large")
    texels = u.map_width * u.map_height
    held = []  # every array the call reads or writes, alive until it returns
    for name, (kind, per, width, output, optional) in _UPDATE_ARRAYS.items():
        value = named.get(name)
        if value is None:
            if not optional:
                raise TypeError(f"update needs {name}")
            continue
        target = out if output else u
        if per == "m":
            setattr(target, name, _map(value, name, texels, out.stride, held))
            continue
        n = width * {"s": sectors, "h": hsvs, "c": u.clusters, "r": u.clusters * u.sections}[per]
        a = _flat(value, name, kind, output, n)
        held.append(a)
        setattr(target, name, a.ctypes.data)
    for i in range(u.n_lights):
        out.reflectance[i] = _map(refl[i], "reflectance", texels, out.stride, held)
        if lit is not None and lit[i] is not None:
            a = _flat(lit[i], "lit", "d", False, sectors)
            held.append(a)
            u.lit[i] = a.ctypes.data
        if phis is not None and phis[i] is not None:
            a = _flat(phis[i], "light_phi", "d", False, sectors)
            held.append(a)
            u.light_phi[i] = a.ctypes.data
    _call(_lib.satf_update_run, handle, ct.byref(u), ct.byref(out))
    return out.lookups


# --- module functions -----------------------------------------------------------


def build(params=None, threads: int = 0, progress=None) -> DB:
    """build(params=None, threads=0, progress=None) -> DB

    progress(done, total) runs on this thread between chunks; a truthy return
    cancels (Cancelled), an exception it raises (KeyboardInterrupt included) is
    raised here once the build has stopped."""
    if progress is not None and not callable(progress):
        raise TypeError("progress must be callable or None")
    if threads < 0:
        raise ValueError("threads must be >= 0 (0: all cores)")
    p = _params_from_dict(params)
    handle = _P()
    _call(_lib.hrirdb_new, ct.byref(p), ct.byref(handle))
    raised = []

    def poll(done, total, _user):
        try:
            return 1 if progress is not None and progress(done, total) else 0
        except BaseException as exc:  # handed back to the caller below
            raised.append(exc)
            return 1

    callback = _PROGRESS(poll)
    err = Error()
    rc = _lib.hrirdb_build(handle, threads, callback, None, ct.byref(err))
    if rc:
        _lib.hrirdb_release(handle)
        if raised:
            raise raised[0]
        _raise(err)
    return DB(handle.value)


def load(path) -> DB:
    """load(path) -> DB (read into memory, verified)"""
    handle = _P()
    _call(_lib.hrirdb_load, os.fsencode(path), ct.byref(handle))
    return DB(handle.value)


def sample(params, index: int, out_density):
    """sample(params, index, out_density f64[G,G]) -> (sigma_mean, (tau_a, tau_s, tau_t))"""
    p = _valid_params(params)
    if not 0 <= index <= 0xFFFFFFFF:
        raise ValueError("index must fit in 32 bits")
    d = _array(out_density, "out_density", "d", True, (p.grid, p.grid))
    sigma, tau = ct.c_double(), (ct.c_float * 3)()
    _call(_lib.hrirdb_sample, ct.byref(p), index, _ptr(d), ct.byref(sigma), tau)
    return sigma.value, tuple(float(t) for t in tau)


def features_of(density):
    """features_of(density f64[G,G]) -> tau"""
    d = _array(density, "density", "d", False, (-1, -1))
    if d.shape[0] != d.shape[1]:
        raise ValueError(f"density must be square, not {d.shape[0]} x {d.shape[1]}")
    tau = (ct.c_float * 3)()
    _call(_lib.hrirdb_features_of, d.shape[0], _ptr(d), tau)
    return tuple(float(t) for t in tau)


def trace(params, density, sigma_mean, phi_v, phi_l, out_e, out_alpha):
    """trace(params, density, sigma, phi_v, phi_l, e, a): one record by the native tracer."""
    p = _valid_params(params)
    d = _array(density, "density", "d", False, (p.grid, p.grid))
    e = _array(out_e, "out_e", "f", True, (p.pixels,))
    a = _array(out_alpha, "out_alpha", "f", True, (p.pixels,))
    _call(_lib.hrirdb_trace, ct.byref(p), _ptr(d), float(sigma_mean), float(phi_v), float(phi_l), _ptr(e), _ptr(a))


def _optional(obj, name: str, kind: str, shape: tuple, held: list):
    if obj is None:
        return None
    a = _array(obj, name, kind, False, shape)
    held.append(a)
    return a.ctypes.data


def frame(
    camera, sizes, look, positions, tangents, normals, faces, uv, spread, alpha, shadow, reflectance, lights, out,
    world=None, world_map=None, fibre_terms=None, fibre_albedo=None,
):  # fmt: skip
    """frame(camera f64[13], (ortho, w, h, samples, two_sided, threads), look f64[11] (v_R, v_TT, v_TRT,
    v_res, offset, the shares' powers RGB, background RGB), positions, tangents, normals, faces, uv,
    spread, alpha, shadow, reflectance, lights f64[N,16], out, world=None, world_map=None, fibre_terms f64[T, F, 10],
    fibre_albedo f64[T, 10] (the lobes' albedos)): the CPU compositor's frame"""
    f, fin = Frame(), FrameInputs()
    try:
        f.ortho, f.width, f.height, f.samples, f.two_sided, f.threads = (int(x) for x in sizes)
    except (TypeError, ValueError, OverflowError):
        raise TypeError("sizes must be (ortho, width, height, samples, two_sided, threads)") from None
    cam = _array(camera, "camera", "d", False, (13,))
    lk = _array(look, "look", "d", False, (11,))
    f.position[:], f.forward[:], f.right[:], f.up[:] = cam[0:3], cam[3:6], cam[6:9], cam[9:12]
    f.scale = cam[12]
    f.lobe_v[:], f.tint[:], f.background[:] = lk[0:4], lk[5:8], lk[8:11]
    f.offset = lk[4]
    if not 0 <= f.threads <= 256:
        raise ValueError(f"threads = {f.threads} must be 0 (one a core) to 256")
    held = []
    pos = _array(positions, "positions", "f", False, (-1, 3))
    nv = pos.shape[0]
    tan = _array(tangents, "tangents", "f", False, (nv, 3))
    nor = _array(normals, "normals", "f", False, (nv, 3))
    fc = _array(faces, "faces", "q", False, (-1, 4))
    nq = fc.shape[0]
    uvs = _array(uv, "uv", "f", False, (nq, 4, 2))
    held += [pos, tan, nor, fc, uvs]
    fin.positions, fin.tangents, fin.normals, fin.faces, fin.uv = (a.ctypes.data for a in held)
    fin.n_vertices, fin.n_faces = nv, nq
    if fibre_terms is None or fibre_albedo is None:
        raise ValueError("the frame needs the fibre's slice: fibre_terms and fibre_albedo")
    terms = _array(fibre_terms, "fibre_terms", "d", False, (-1, -1, 10))
    albedo = _array(fibre_albedo, "fibre_albedo", "d", False, (terms.shape[0], 10))
    held += [terms, albedo]
    fin.fibre_terms, fin.fibre_albedo = terms.ctypes.data, albedo.ctypes.data
    fin.fibre_theta, fin.fibre_phi = terms.shape[0], terms.shape[1]
    fin.spread = _optional(spread, "spread", "f", (nq,), held)
    if spread is not None:
        sp = held[-1]
        bad = np.flatnonzero(~(np.isfinite(sp) & (sp >= 0)))
        if bad.size:
            raise ValueError(f"spread holds {sp[bad[0]]:g} (face {bad[0]})")
    al = _array(alpha, "alpha", "f", False, (-1, -1))
    held.append(al)
    hw = al.shape
    fin.alpha, fin.map_height, fin.map_width = al.ctypes.data, hw[0], hw[1]
    fin.shadow = _optional(shadow, "shadow", "f", hw, held)
    ld = _array(lights, "lights", "d", False, (-1, 16))  # hrir.lights.Light.packed
    n_lights = ld.shape[0]
    if n_lights > 64:
        raise ValueError(f"{n_lights} lights: at most 64")
    if not isinstance(reflectance, list) or len(reflectance) != n_lights:
        raise ValueError("reflectance must be a list of one map per light")
    maps = (_P * max(1, n_lights))()
    packed = (Light * max(1, n_lights))()
    for i in range(n_lights):
        m = _array(reflectance[i], "reflectance", "f", False, hw)
        held.append(m)
        maps[i] = m.ctypes.data
        r = ld[i]
        if not (0 <= r[0] <= _LIGHT_AREA and r[0] == np.floor(r[0])) or not np.isfinite(r[1]):
            raise ValueError(f"light {i}: kind {r[0]:g} is not one of 0..3, or its shadow flag is not finite")
        x = packed[i]
        x.kind, x.shadow = int(r[0]), int(r[1] != 0)
        x.position[:], x.direction[:], x.colour[:] = r[2:5], r[5:8], r[8:11]
        x.strength, x.spot_edge, x.cutoff, x.spot_smooth, x.area = r[11:16]
    fin.reflectance = ct.cast(maps, _P)
    fin.lights = ct.cast(packed, _P)
    fin.n_lights = n_lights
    fin.world = _optional(world, "world", "d", (9, 3), held)
    fin.world_map = _optional(world_map, "world_map", "f", hw, held)
    if f.width < 1 or f.height < 1:
        raise ValueError(f"image size {f.width} x {f.height} is empty")
    o = _array(out, "out", "f", True, (f.height, f.width, 4))
    _call(_lib.satf_frame_render, ct.byref(f), ct.byref(fin), o.ctypes.data)


def fibre_bake(n_theta: int, n_u: int, n_phi: int, n_h: int, ior: float, radial_roughness: float, threads: int = 0):
    """fibre_bake(n_theta, n_u, n_phi, n_h, ior, radial_roughness, threads) -> f64[n_theta, n_u, n_phi, 4]:
    the fibre's h-averaged azimuthal table (native/src/fibre.h; hrir.fibre.azimuthal_table defines it)."""
    sizes = [_int(x, n, 1, 65536, "{name} = {x} is outside the table's sizes") for x, n in (
        (n_theta, "n_theta"), (n_u, "n_u"), (n_phi, "n_phi"), (n_h, "n_h"))]  # fmt: skip
    t = _int(threads, "threads", 0, 256, "{name} = {x} must be 0 (one a core) to 256")
    out = np.empty((sizes[0], sizes[1], sizes[2], 4), np.float64)
    _call(_lib.satf_fibre_bake, *sizes, float(ior), float(radial_roughness), t, out.ctypes.data)
    return out


def shadow_depth(centres, mass, origin, basis, half: float, h: float, volume: float, cells: int, out, threads=0):
    """shadow_depth(centres f64[M, 3], mass f64[M], origin (3), basis (3 x 3: columns u, v, w), half,
    h, volume, cells, out f64[M], threads): one light's optical depth at M points through its grid
    (native/src/global_shadow.h); fills and returns out."""
    pts = _array(centres, "centres", "d", False, (-1, 3))
    w = _flat(mass, "mass", "d", False, len(pts))
    o = _flat(out, "out", "d", True, len(pts))
    grid = ShadowGrid()
    grid.origin[:] = [float(x) for x in np.asarray(origin, np.float64).reshape(3)]
    b = np.asarray(basis, np.float64).reshape(3, 3)
    for i in range(3):
        grid.basis[i][:] = [float(x) for x in b[i]]
    grid.half, grid.h, grid.volume = float(half), float(h), float(volume)
    grid.cells = _int(cells, "cells", 2, _constant("SATF_GLOBAL_SHADOW_MAX_CELLS"), "{name} = {x}: 2 to 1024 a side")
    t = _int(threads, "threads", 0, 256, "{name} = {x} must be 0 (one a core) to 256")
    _call(_lib.satf_global_shadow_depth, ct.byref(grid), _ptr(pts), _ptr(w), len(pts), t, _ptr(o))
    return o


def azimuths(source, centres, e_s, e_t, out, threads: int = 0):
    """azimuths(source (from_point, (x, y, z)), centres, e_s, e_t f64[M, 3], out f64[M], threads):
    each sector's azimuth of the source in its frame, as the update makes it (native/src/update.h);
    fills and returns out."""
    s = Source()
    _source(source, "source", s)
    c = _array(centres, "centres", "d", False, (-1, 3))
    a, b = (_array(x, n, "d", False, c.shape) for x, n in ((e_s, "e_s"), (e_t, "e_t")))
    o = _flat(out, "out", "d", True, len(c))
    t = _int(threads, "threads", 0, 256, "{name} = {x} must be 0 (one a core) to 256")
    _call(_lib.satf_update_azimuths, ct.byref(s), _ptr(c), _ptr(a), _ptr(b), len(c), t, _ptr(o))
    return o


def hidden_depth(rings, order, width: int, height: int, out, threads: int = 0):
    """hidden_depth(rings f64[N, 6] (ax, ay, bx, by, half width in cells, depth), order i64[N] (front
    to back) or None, width, height, out f64[N], threads): the least optical depth in front of each
    ring in a width x height buffer (native/src/hidden.h); fills and returns out."""
    r = _array(rings, "rings", "d", False, (-1, _constant("SATF_HIDDEN_RING")))
    o = _flat(out, "out", "d", True, len(r))
    q = None if order is None else _flat(order, "order", "q", False, len(r))
    most = _constant("SATF_HIDDEN_MAX_CELLS")
    w = _int(width, "width", 1, most, "{name} = {x}: 1 to " + str(most) + " cells")
    h = _int(height, "height", 1, most, "{name} = {x}: 1 to " + str(most) + " cells")
    t = _int(threads, "threads", 0, 256, "{name} = {x} must be 0 (one a core) to 256")
    _call(_lib.satf_hidden_depth, _ptr(r), _ptr(q), len(r), w, h, t, _ptr(o))
    return o
