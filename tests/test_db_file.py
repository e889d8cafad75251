"""The DB file: round trip, atomic save, a specific error for every kind of bad file."""

import os
import struct
from pathlib import Path

import numpy as np
import pytest

from hrir import db, db_cache


@pytest.fixture()
def saved(small_db, tmp_path):
    path = small_db.save(tmp_path / "x.hrirdb")
    return path, path.read_bytes()


def write(tmp_path, data):
    bad = tmp_path / "bad.hrirdb"
    bad.write_bytes(data)
    return bad


def test_round_trip(small_db, saved):
    path, data = saved
    assert len(data) == small_db.params.record_bytes()
    back = db.load(path)
    assert back.params == small_db.params
    assert np.array_equal(back.records(), small_db.records())
    assert np.array_equal(back.features(), small_db.features())
    assert back.checksum == small_db.checksum
    q = small_db.features()[:5]
    assert np.array_equal(back.lookup(q, 0.3, 1.1)[0], small_db.lookup(q, 0.3, 1.1)[0])


def test_save_leaves_no_temporary_file(small_db, tmp_path):
    small_db.save(tmp_path / "a.hrirdb")
    assert [p.name for p in tmp_path.iterdir()] == ["a.hrirdb"]
    with pytest.raises(OSError, match="cannot create"):
        small_db.save(tmp_path / "missing" / "a.hrirdb")
    assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize(
    ("mangle", "error", "message"),
    [
        (lambda b: b[:-1], db.TruncatedDatabase, "truncated"),
        (lambda b: b[:100], db.TruncatedDatabase, "truncated inside its header"),
        (lambda b: b"", db.NotADatabase, "not an HRIR-DB"),
        (lambda b: b"PNG" * 100, db.NotADatabase, "bad magic"),
        (lambda b: b + b"\0" * 8, db.CorruptDatabase, "after its records"),
        (lambda b: b[:-7] + bytes([b[-7] ^ 0x10]) + b[-6:], db.CorruptDatabase, "checksum"),
        (lambda b: b[:8] + struct.pack("<I", 2) + b[12:], db.WrongVersion, "version 2"),
        (lambda b: b[:12] + struct.pack(">I", 0x01020304) + b[16:], db.WrongEndian, "byte order"),
        (lambda b: b[:40] + bytes([b[40] ^ 1]) + b[41:], db.CorruptDatabase, "header checksum"),
    ],
)
def test_bad_files_give_a_specific_error(saved, tmp_path, mangle, error, message):
    _, data = saved
    bad = write(tmp_path, mangle(data))
    with pytest.raises(error, match=message) as info:
        db.load(bad)
    assert isinstance(info.value, db.DBFileError) and str(bad) in str(info.value)


def test_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(OSError, match="cannot open"):
        db.load(tmp_path / "nothing.hrirdb")
    with pytest.raises(OSError):
        db.load(tmp_path)  # a folder


def test_cache_rebuilds_a_corrupt_file_and_reuses_a_good_one(small_params, tmp_path):
    first = db_cache.cached(tmp_path, small_params)
    path = db_cache.cache_path(tmp_path, small_params)
    assert first.path == path and path.exists()
    mtime = os.stat(path).st_mtime_ns
    again = db_cache.cached(tmp_path, small_params)
    assert again.checksum == first.checksum and os.stat(path).st_mtime_ns == mtime
    path.write_bytes(path.read_bytes()[:500])
    rebuilt = db_cache.cached(tmp_path, small_params)
    assert rebuilt.checksum == first.checksum and len(path.read_bytes()) == small_params.record_bytes()


def test_params_hash_is_stable_and_specific():
    a, b = db.DBParams(), db.DBParams(grid=16.0)
    assert a == b and a.content_hash() == b.content_hash()
    assert a.content_hash() == db.DBParams(**a.as_dict()).content_hash()
    assert a.replace(seed=1).content_hash() != a.content_hash()
    assert a.replace(c_alpha=0.36).content_hash() != a.content_hash()
    with pytest.raises(AttributeError):
        a.grid = 3


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"grid": 1}, "grid"),
        ({"pixels": 0}, "pixels"),
        ({"c_alpha": float("nan")}, "c_alpha"),
        ({"sigma_min": 0.5, "sigma_max": 0.2}, "sigma_min"),
        ({"samples": 1 << 21}, "samples"),
        ({"view_bins": 0}, "view_bins"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"grid": 2.5}, "grid"),
        ({"samples": 1 << 20, "view_bins": 720, "light_bins": 720}, "MiB"),
    ],
)
def test_absurd_parameters_are_refused_by_name(changes, name):
    with pytest.raises(ValueError, match=name):
        db.DBParams(**changes)


def test_progress_is_reported_and_can_cancel(small_params):
    seen = []
    db.build(small_params.replace(samples=300), progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (300, 300) and all(t == 300 for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    with pytest.raises(db.BuildCancelled):
        db.build(small_params.replace(samples=3000), progress=lambda done, total: True)

    class Stop(Exception):
        pass

    def boom(done, total):
        raise Stop

    with pytest.raises(Stop):
        db.build(small_params.replace(samples=3000), progress=boom)


def test_the_linux_wheel_imports_on_python_3_13(tmp_path):
    """Blender 5.x runs Python 3.13: the one py3 wheel (ctypes over a plain library) loads there too."""
    import subprocess
    import zipfile

    root = Path(__file__).resolve().parent.parent
    py313 = root / ".venv313" / "bin" / "python"  # made by the Makefile (bpy 5.2.3, numpy)
    if not py313.is_file():
        pytest.skip("no .venv313 (python3.13 is not on this machine)")
    (wheel,) = (root / "wheels").glob("satf_hair_native-*-py3-none-manylinux_2_17_x86_64.whl")
    zipfile.ZipFile(wheel).extractall(tmp_path)
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); from satf_hair_native import _hrirdb as h;"
        "d = h.build({'samples': 4, 'view_bins': 2, 'light_bins': 2}); print(d.info()['checksum'])"
    )
    out = subprocess.run([str(py313), "-c", code, str(tmp_path)], capture_output=True, text=True, check=True)
    here = db.build(db.DBParams(samples=4, view_bins=2, light_bins=2)).checksum
    assert int(out.stdout) == here


def test_build_time_estimate_scales_with_the_work():
    base = db.estimate_seconds(db.DBParams(), cores=2)
    assert 0.05 < base < 2.0  # the default builds in ~0.3 s on the project's 2 cores
    assert db.estimate_seconds(db.DBParams(samples=2000), cores=2) == pytest.approx(2 * base)
    assert db.estimate_seconds(db.DBParams(), cores=1) == pytest.approx(2 * base)
    assert set(db.PRESETS) == {"draft", "default", "high"}
    with pytest.raises(ValueError, match="unknown DB preset"):
        db.preset("ultra")
