"""The native library on every platform: the ctypes binding agrees with the
library it opens, every platform's binary carries the entry points it calls,
and the file hard cases of issue 15 (paths in any script, long paths, a
read-only cache, a file replaced while held open) on this machine."""

import ctypes as ct
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hrir import db, db_cache, native, shading_settings

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "native"))
import build as native_build  # noqa: E402  native/build.py

pytestmark = pytest.mark.skipif(not native.AVAILABLE, reason=f"native library: {native.PROBLEM}")


def test_the_bindings_structs_are_the_librarys():
    assert native.ext.layout_mismatches() == []


def test_the_frames_shading_members_are_the_declared_ones_in_order():
    """satf_frame's members from lobe_v on are hrir/shading_settings.py's
    FRAME_FIELDS, doubles back to back to the struct's end: the floats
    hrir.lighting.packed lays out in that order land where the library reads
    them (the binding's struct is held to the library's above)."""
    fields = native.ext.Frame._fields_
    first = [name for name, _ in fields].index(shading_settings.FRAME_FIELDS[0][0])
    shading = fields[first:]
    assert all((kind._type_ if issubclass(kind, ct.Array) else kind) is ct.c_double for _, kind in shading)
    assert [(name, ct.sizeof(kind) // ct.sizeof(ct.c_double)) for name, kind in shading] == list(
        shading_settings.FRAME_FIELDS
    )
    start = getattr(native.ext.Frame, shading[0][0]).offset
    assert ct.sizeof(native.ext.Frame) - start == ct.sizeof(ct.c_double) * len(shading_settings.PACKED)


def test_every_entry_point_the_binding_calls_is_exported_and_nothing_else():
    lib = Path(native.ext.__file__).with_name(native.ext.LIBRARY)
    fmt, machine, names = native_build.describe(lib)
    assert (fmt, machine) == ("ELF", "x86-64")
    assert set(native_build.binding_entry_points()) == set(native.ext.ENTRY_POINTS)
    assert set(native.ext.ENTRY_POINTS) <= names
    assert {n for n in names if not n.startswith(("hrirdb_", "satf_"))} == set()  # -fvisibility=hidden


@pytest.mark.parametrize("platform", sorted(native_build.PLATFORMS))
def test_each_platforms_wheel_holds_its_library_and_the_binding(platform):
    import zipfile

    _, tag, lib, _, _ = native_build.PLATFORMS[platform]
    (wheel,) = (ROOT / "wheels").glob(f"satf_hair_native-*-py3-none-{tag}.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert f"satf_hair_native/{lib}" in names and "satf_hair_native/_hrirdb.py" in names
    assert not [n for n in names if n.endswith((".so", ".dll", ".dylib")) and not n.endswith(lib)]


def test_a_library_that_cannot_load_leaves_the_fallback_with_the_reason(tmp_path):
    bogus = tmp_path / "libsatf_hrirdb.so"
    bogus.write_bytes(b"not a shared library")
    code = "from hrir import native; print(native.AVAILABLE); print(native.status())"
    env = dict(os.environ, SATF_HAIR_NATIVE_LIBRARY=str(bogus), PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    available, status = out.splitlines()
    assert available == "False" and str(bogus) in status and "running on numpy" in status


def test_a_cache_in_another_script_with_spaces(small_params, tmp_path):
    folder = tmp_path / "Users" / "Zoë Müller 山田" / "AppData" / "satf cache"
    made = db_cache.cached(folder, small_params, threads=1)
    assert made.path.parent == folder and db.load(made.path).checksum == made.checksum


def test_a_cache_path_over_260_characters(small_params, tmp_path):
    folder = tmp_path.joinpath(*[f"a-folder-name-of-forty-characters-{i:04d}" for i in range(7)])
    made = db_cache.cached(folder, small_params, threads=1)
    assert len(str(made.path)) > 300 and db.load(made.path).checksum == made.checksum


def test_windows_long_paths_get_the_prefix_and_short_ones_stay():
    long = "C:\\Users\\Zoë\\" + "\\".join(["x" * 40] * 7) + "\\hrir-0.hrirdb"
    assert str(db_cache.long_path(long, windows=True)) == "\\\\?\\" + long
    share = "\\\\server\\share\\" + "\\".join(["y" * 40] * 7)
    assert str(db_cache.long_path(share, windows=True)) == "\\\\?\\UNC\\server\\share\\" + "\\".join(["y" * 40] * 7)
    assert str(db_cache.long_path("C:\\short\\hrir.hrirdb", windows=True)) == "C:\\short\\hrir.hrirdb"
    assert db_cache.long_path("/" + "z" * 300) == Path("/" + "z" * 300)  # not Windows: unchanged


def test_on_windows_a_saves_owner_is_asked_for_not_signalled(monkeypatch):
    """os.kill(pid, 0) ends the process on Windows: the stale check must not call it there."""
    monkeypatch.setattr(sys, "platform", "win32")
    monkeypatch.setattr(os, "kill", lambda *a: pytest.fail("os.kill on Windows terminates the process"))
    monkeypatch.setattr(db_cache, "_windows_process_alive", lambda pid: pid == 42)
    assert db_cache._process_alive(42) and not db_cache._process_alive(43)


def test_a_read_only_cache_keeps_the_db_in_memory_once(small_params, tmp_path):
    """A cache 'folder' that cannot be made (a file in its way: works as root too)."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_bytes(b"")
    said = []
    first = db_cache.cached(blocker / "cache", small_params, threads=1, unsaved=said.append)
    again = db_cache.cached(blocker / "cache", small_params, threads=1, unsaved=said.append)
    assert first is again and first.path is None and len(said) == 1
    assert "cannot write the HRIR-DB cache" in said[0] and "kept in memory" in said[0]
    with pytest.raises(db_cache.CacheError):  # without `unsaved`: refused, as the bake command wants
        db_cache.cached(blocker / "cache", small_params, threads=1)


def test_a_db_file_replaced_while_another_process_reads_it(small_params, tmp_path):
    """POSIX replaces a file held open (Windows refuses: the C suite under Wine
    tests that the old file stays); the holder keeps reading the whole old one."""
    path = tmp_path / "held.hrirdb"
    old = db.build(small_params, threads=1)
    old.save(path)
    new = db.build(small_params.replace(seed=small_params.seed + 1), threads=1)
    reader = "import sys; f = open(sys.argv[1], 'rb'); print(flush=True); input(); sys.stdout.buffer.write(f.read())"
    holder = subprocess.Popen([sys.executable, "-c", reader, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        holder.stdout.readline()  # it holds the file open now
        new.save(path)
        was, _ = holder.communicate(b"\n", timeout=30)
    finally:
        holder.kill()
    assert db.load(path).checksum == new.checksum
    kept = tmp_path / "was.hrirdb"
    kept.write_bytes(was)
    assert db.load(kept).checksum == old.checksum
    assert not list(tmp_path.glob("held.hrirdb.tmp-*"))


def test_the_platform_report_says_every_binary_is_what_it_claims():
    """`make platforms` wrote it: format, machine, entry points, and the C suite under emulation."""
    import json

    report = ROOT / "bench" / "results" / "platforms.json"
    if not report.is_file():
        pytest.skip("no platforms report: make platforms")
    rows = {r["platform"]: r for r in json.loads(report.read_text())["platforms"]}
    assert sorted(rows) == sorted(native_build.PLATFORMS)
    for row in rows.values():
        assert row["format_ok"] and not row["missing_entry_points"] and not row["unexpected_exports"], row
    assert rows["macos-arm64"]["signed"]  # Apple silicon loads no unsigned code
    for emulated in ("windows-x64", "linux-arm64"):
        suite = rows[emulated]["suite"]
        assert suite["failed"] == 0 and suite["passed"] == suite["total"] > 100, suite


def test_native_arrays_cross_without_copies():
    """A view, not a copy, reaches the library: outputs land in the caller's array."""
    d = db.build(db.DBParams(samples=8, view_bins=2, light_bins=2), threads=1)
    tau = np.zeros((3, 3), np.float32)
    out = np.full(3, -7, np.int64)
    d._native.nearest(tau, out)
    assert (out >= 0).all()
