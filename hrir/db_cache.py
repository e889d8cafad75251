"""The HRIR-DB's cache on disk: a DB found, or built and saved, by its parameters'
hash, and the folder's housekeeping (its files, interrupted saves, usage,
clearing, Windows' long paths).

Its own home so that hrir/db.py stays the DB's face (parameters, build, load,
look-up); it reads db.py, never the other way round.
"""

from __future__ import annotations

import ntpath
import os
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path

from .db import HRIRDB, DBError, DBFileError, DBParams, build, load


class CacheError(DBError, OSError):
    """The cache folder cannot hold the DB; the message names the folder and the cause."""


def cache_path(folder: str | os.PathLike, params: DBParams) -> Path:
    return long_path(Path(folder) / f"hrir-{params.content_hash()}.hrirdb")


WINDOWS_PATH_LIMIT = 260  # MAX_PATH: longer paths need the long-path prefix where long paths are not enabled


def long_path(path: str | os.PathLike, windows: bool | None = None) -> Path:
    r"""`path`, made usable past 260 characters on Windows: absolute, with the
    \\?\ prefix (\\?\UNC\ for a share) when it is that long (Python's own
    calls then work whatever the system's long-path setting; the native
    library adds the prefix itself). Unchanged elsewhere."""
    windows = sys.platform == "win32" if windows is None else windows
    text = os.fspath(path)
    if not windows or text.startswith("\\\\?\\") or len(text) < WINDOWS_PATH_LIMIT - 12:
        return Path(path)
    full = ntpath.abspath(text) if windows and sys.platform == "win32" else ntpath.normpath(text)
    if len(full) < WINDOWS_PATH_LIMIT - 12:
        return Path(full)
    if full.startswith("\\\\"):
        return Path("\\\\?\\UNC\\" + full[2:])
    return Path("\\\\?\\" + full)


_UNSAVED: dict = {}  # (folder, params) -> a DB its cache folder could not hold, kept for this process


def cached(
    folder: str | os.PathLike,
    params: DBParams | None = None,
    progress: Callable[[int, int], object] | None = None,
    threads: int = 0,
    unsaved: Callable[[str], object] | None = None,
) -> HRIRDB:
    """Load the DB for `params` from `folder`, building and saving it when absent
    or unusable (a bad cache file is replaced, never trusted). Safe with other
    threads and processes on the same folder: each save writes a temporary
    file of its own and renames it, so a reader sees a whole DB or none.

    A folder that cannot hold it (read-only, full, not a folder) raises
    CacheError; with `unsaved` given, that is said to unsaved(message) once
    instead and the DB (path None) is kept for this process, so that the
    artist's work goes on and the build is not repeated until the next session."""
    params = params or DBParams()
    path = cache_path(folder, params)
    key = (os.fspath(path), params)
    if unsaved is not None and key in _UNSAVED:
        return _UNSAVED[key]
    if path.exists():
        try:
            db = load(path)
            if db.params == params:
                return db
        except DBFileError:
            pass
    db = build(params, progress, threads)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        db.save(path)
    except OSError as exc:
        cause = exc.strerror or str(exc)
        error = CacheError(f"cannot write the HRIR-DB cache in {path.parent}: {cause}")
        if unsaved is None:
            raise error from exc
        unsaved(f"{error}; the DB is kept in memory for this session and built again in the next")
        _UNSAVED[key] = db
        return db
    db.path = path
    return db


# A save writes "<name>.tmp-<pid>-XXXXXX" beside its file (native/src/file.c) and
# renames it; one left behind was interrupted. Stale: untouched for a minute and
# its process gone from this machine, or untouched for an hour (another machine's,
# on a shared folder).
_TEMPORARY = re.compile(r"hrir-[0-9a-f]+\.hrirdb\.tmp-(\d+)-\w+")
STALE_SECONDS = (60.0, 3600.0)


def cache_files(folder: str | os.PathLike) -> list[Path]:
    """The DB files of a cache folder."""
    folder = Path(folder)
    return sorted(folder.glob("hrir-*.hrirdb")) if folder.is_dir() else []


def _process_alive(pid: int) -> bool:
    if sys.platform == "win32":
        return _windows_process_alive(pid)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):  # PermissionError among them: someone else's process; keep its file
        return True
    return True


def _windows_process_alive(pid: int) -> bool:
    """Whether process `pid` runs, on Windows, where os.kill(pid, 0) would end it
    (TerminateProcess): its exit code, STILL_ACTIVE while it runs."""
    import ctypes

    kernel32 = ctypes.WinDLL("kernel32", use_last_error=True)
    handle = kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
    if not handle:
        return ctypes.get_last_error() == 5  # access denied: someone else's process, alive
    try:
        code = ctypes.c_ulong()
        return not kernel32.GetExitCodeProcess(handle, ctypes.byref(code)) or code.value == 259
    finally:
        kernel32.CloseHandle(handle)


def stale_temporaries(folder: str | os.PathLike, now: float | None = None) -> list[Path]:
    """Temporary files of saves that never finished (killed, crashed, power cut)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    now = time.time() if now is None else now
    out = []
    for f in folder.glob("hrir-*.hrirdb.tmp-*"):
        m = _TEMPORARY.fullmatch(f.name)
        try:
            age = now - f.stat().st_mtime
        except FileNotFoundError:  # renamed or cleared meanwhile
            continue
        if m and (age > STALE_SECONDS[1] or (age > STALE_SECONDS[0] and not _process_alive(int(m.group(1))))):
            out.append(f)
    return sorted(out)


def _sizes(files) -> tuple[list[Path], int]:
    """The files that still exist and their total size (another process may clear them)."""
    kept, total = [], 0
    for f in files:
        try:
            total += f.stat().st_size
        except FileNotFoundError:
            continue
        kept.append(f)
    return kept, total


def cache_usage(folder: str | os.PathLike) -> dict:
    """What the cache folder holds: DB files and stale temporaries, counts and bytes."""
    dbs, db_bytes = _sizes(cache_files(folder))
    stale, stale_bytes = _sizes(stale_temporaries(folder))
    return {"databases": len(dbs), "stale": len(stale), "bytes": db_bytes + stale_bytes, "stale_bytes": stale_bytes}


def clear_cache(folder: str | os.PathLike) -> dict:
    """Delete the folder's DB files and stale temporaries (never a save in
    progress); returns what was removed, as cache_usage counts it."""
    removed = {"databases": 0, "stale": 0, "bytes": 0, "stale_bytes": 0}
    for kind, files in (("databases", cache_files(folder)), ("stale", stale_temporaries(folder))):
        for f in files:
            try:
                size = f.stat().st_size
                f.unlink()
            except FileNotFoundError:  # another process cleared it first
                continue
            removed[kind] += 1
            removed["bytes"] += size
            if kind == "stale":
                removed["stale_bytes"] += size
    return removed
