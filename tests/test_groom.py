"""Grooms in: real TressFX files, .hair files, arrays and Curves data; bad input refused by name."""

import os
import struct
from pathlib import Path

import numpy as np
import pytest

from hrir import groom

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
TFX = sorted((DATA / "tressfx").glob("*.tfx"))


def write_hair(path, strands, thickness=None, bits=None, default_segments=0):
    counts = [len(s) for s in strands]
    points = np.concatenate(strands).astype("<f4")
    if bits is None:
        bits = 1 | 2 | (4 if thickness is not None else 0)
    header = struct.pack(
        "<4sIIIIff3f88s", b"HAIR", len(strands), len(points), bits, default_segments, 0.1, 1.0, 0.5, 0.4, 0.3, b"test"
    )
    body = b""
    if bits & 1:
        body += np.array([c - 1 for c in counts], "<u2").tobytes()
    if bits & 2:
        body += points.tobytes()
    if bits & 4:
        body += np.asarray(thickness, "<f4").tobytes()
    Path(path).write_bytes(header + body)
    return Path(path)


@pytest.mark.skipif(not TFX, reason="../shared/data is absent")
@pytest.mark.parametrize("path", TFX, ids=lambda p: p.name)
def test_real_tressfx_grooms_load(path):
    g = groom.load(path)
    per = 32 if "ratboy" in path.name else 16
    assert g.points.dtype == np.float32 and g.points.shape == (g.strand_count * per, 3)
    assert (g.counts == per).all() and g.offsets[-1] == len(g.points)
    assert np.isfinite(g.points).all() and (g.lengths() > 0).all()
    if "ponytail" in path.name:  # Y up turned Z up: a ponytail hangs down from its roots
        tips = g.points[g.offsets[1:] - 1]
        assert np.mean(tips[:, 2] < g.roots()[:, 2]) > 0.5


def test_hair_file_round_trip(tmp_path):
    strands = [np.array([[0, 0, 0], [0, 0, 1], [0, 0.1, 2]]), np.array([[1, 0, 0], [1, 0, 1.5]])]
    path = write_hair(tmp_path / "a.hair", strands, thickness=[0.2] * 5)
    g = groom.load(path)
    assert g.strand_count == 2 and g.counts.tolist() == [3, 2]
    np.testing.assert_allclose(g.points, np.concatenate(strands))
    np.testing.assert_allclose(g.radii, 0.1)
    np.testing.assert_allclose(g.lengths(), [1 + np.hypot(0.1, 1), 1.5], rtol=1e-6)


def test_hair_file_with_default_segments(tmp_path):
    strands = [np.array([[0, 0, 0], [0, 0, 1.0]])] * 3
    g = groom.load(write_hair(tmp_path / "d.hair", strands, bits=2, default_segments=1))
    assert g.counts.tolist() == [2, 2, 2] and g.radii is not None


@pytest.mark.parametrize(
    ("mangle", "message"),
    [
        (lambda b: b[:-1], "truncated"),
        (lambda b: b + b"\0", "header announces"),
        (lambda b: b"HAIX" + b[4:], "bad magic"),
        (lambda b: b[:50], "shorter than the 128-byte"),
        (lambda b: b[:12] + struct.pack("<I", 1) + b[16:], "no points array"),
        (lambda b: b[:4] + struct.pack("<I", 3) + b[8:], "header announces"),
    ],
)
def test_malformed_hair_files_are_refused_by_name(tmp_path, mangle, message):
    good = write_hair(tmp_path / "g.hair", [np.array([[0, 0, 0], [0, 0, 1.0]])] * 2).read_bytes()
    bad = tmp_path / "bad.hair"
    bad.write_bytes(mangle(good))
    with pytest.raises(groom.GroomError, match=message) as info:
        groom.load(bad)
    assert str(bad) in str(info.value)


def test_hair_segments_that_disagree_with_the_point_count(tmp_path):
    path = write_hair(tmp_path / "s.hair", [np.array([[0, 0, 0], [0, 0, 1], [0, 0, 2.0]])])
    data = bytearray(path.read_bytes())
    data[128:130] = struct.pack("<H", 5)
    path.write_bytes(bytes(data))
    with pytest.raises(groom.GroomError, match="add up"):
        groom.load(path)


@pytest.mark.skipif(not TFX, reason="../shared/data is absent")
@pytest.mark.parametrize(
    ("mangle", "message"),
    [
        (lambda b: b[:-4], "truncated"),
        (lambda b: b[:100], "truncated inside"),
        (lambda b: struct.pack("<f", 7.0) + b[4:], "version"),
        (lambda b: struct.pack("<f", float("nan")) + b[4:], "version"),
        (lambda b: b[:8] + struct.pack("<I", 1) + b[12:], "at least 2"),
        (lambda b: b[:4] + struct.pack("<I", 0) + b[8:], "no strands"),
        (lambda b: b[:4] + struct.pack("<I", 2**31) + b[8:], "need"),
    ],
)
def test_malformed_tfx_files_are_refused_by_name(tmp_path, mangle, message):
    for source in (DATA / "tressfx" / "ponytail_tail.tfx", DATA / "tressfx" / "ratboy_mohawk.tfx"):
        bad = tmp_path / "bad.tfx"
        bad.write_bytes(mangle(source.read_bytes()))
        with pytest.raises(groom.GroomError, match=message):
            groom.load(bad)


def test_unknown_format_and_missing_file(tmp_path):
    with pytest.raises(groom.GroomError, match="unknown groom format"):
        groom.load(tmp_path / "x.abc")
    with pytest.raises(FileNotFoundError):
        groom.load(tmp_path / "x.hair")


def good_and_bad():
    line = np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, 2.0]])
    return [line, line + 1, np.array([[0, 0, np.nan], [0, 0, 1.0]]), line[:1], np.zeros((3, 3)), line + 2]


def test_bad_strands_are_named_or_skipped_and_counted():
    strands = good_and_bad()
    with pytest.raises(groom.GroomError, match=r"strand 2 has NaN or Inf.*2 more bad strands"):
        groom.from_strands(strands)
    g = groom.from_strands(strands, skip_bad=True)
    assert g.strand_count == 3 and g.skipped == 3
    np.testing.assert_allclose(g.strand(2), strands[5])
    with pytest.raises(groom.GroomError, match="1 point"):
        groom.from_strands([strands[3]])
    with pytest.raises(groom.GroomError, match="zero length"):
        groom.from_strands([strands[4]])
    with pytest.raises(groom.GroomError, match="none of its"):
        groom.from_strands(strands[2:5], skip_bad=True)
    with pytest.raises(groom.GroomError, match="no strands"):
        groom.from_strands([])


def test_arrays_are_checked():
    with pytest.raises(groom.GroomError, match="N x 3"):
        groom.from_arrays(np.zeros((4, 2)), [0, 4])
    with pytest.raises(groom.GroomError, match="rise from 0"):
        groom.from_arrays(np.zeros((4, 3)), [0, 3])
    with pytest.raises(groom.GroomError, match="integer"):
        groom.from_arrays(np.zeros((4, 3)), [0.0, 4.0])
    with pytest.raises(groom.GroomError, match="radii"):
        groom.from_arrays(np.arange(12.0).reshape(4, 3), [0, 4], radii=[1, 2])


def test_curves_are_moved_to_world_space():
    pos = np.array([[0, 0, 0], [0, 0, 1.0], [1, 0, 0], [1, 0, 1.0]])
    m = np.diag([2.0, 2.0, 2.0, 1.0])
    m[:3, 3] = [10, 0, 0]
    g = groom.from_curves(pos, [0, 2, 4], radii=[0.01] * 4, matrix=m)
    np.testing.assert_allclose(g.points[3], [12, 0, 2])
    np.testing.assert_allclose(g.radii, 0.02)


@pytest.mark.parametrize("path", sorted((Path(__file__).parent / "fuzz_groom_corpus").iterdir()), ids=lambda p: p.name)
def test_fuzzer_finds_stay_fixed(path, tmp_path):
    """Every input the groom fuzzer kept (tests/fuzz_groom.py) gives a Groom or a GroomError."""
    data = path.read_bytes()
    target = tmp_path / ("x.tfx" if data[0] & 1 else "x.hair")
    target.write_bytes(data[1:])
    try:
        g = groom.load(target, skip_bad=bool(data[0] & 2))
    except groom.GroomError:
        return
    assert np.isfinite(g.points).all()


def _peak_bytes(call) -> int:
    """Peak traced allocation (numpy reports its arrays to tracemalloc) while `call` runs."""
    import tracemalloc

    tracemalloc.start()
    try:
        call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _tfx4_header(strands: int, per: int) -> bytes:
    header = bytearray(groom.TFX4_HEADER)
    struct.pack_into("<fIII", header, 0, 4.0, strands, per, groom.TFX4_HEADER)
    return bytes(header)


def test_groom_files_are_read_in_memory_bounded_by_twice_their_size(tmp_path):
    """A 1 M-point .hair with thickness and a 1 M-point TressFX 4 file: peak at most
    2 x the file (it was ~8 x: the whole file, then float64 copies of it)."""
    rng = np.random.default_rng(0)
    strands = 1 << 16
    per = 16
    base = rng.normal(size=(strands, 1, 3)).astype(np.float32)
    pts = base + np.linspace(0, 1, per, dtype=np.float32)[None, :, None] * np.array([0, 0, 1], np.float32)
    hair = write_hair(tmp_path / "big.hair", list(pts), thickness=np.full(strands * per, 0.01))
    loaded = []
    peak = _peak_bytes(lambda: loaded.append(groom.load(hair)))
    assert loaded[0].strand_count == strands
    assert peak <= 2 * hair.stat().st_size, (peak, hair.stat().st_size)
    tfx = tmp_path / "big.tfx"
    body = np.concatenate([pts[:, :, [0, 2, 1]] * [1, 1, -1], np.ones((strands, per, 1), np.float32)], axis=2)
    tfx.write_bytes(_tfx4_header(strands, per) + body.astype("<f4").tobytes())
    peak = _peak_bytes(lambda: loaded.append(groom.load(tfx)))
    np.testing.assert_allclose(loaded[1].points, loaded[0].points, atol=1e-6)
    assert peak <= 2 * tfx.stat().st_size, (peak, tfx.stat().st_size)


def test_a_huge_file_is_refused_from_its_header_not_read(tmp_path):
    """2 GiB of zeros (sparse, no disk used): refused by its header in well under a
    second and a few KiB; with a valid header and zeros behind it, a GroomError (every
    strand has zero length), not MemoryError."""
    import time

    zeros = tmp_path / "zeros.hair"
    with open(zeros, "wb") as f:
        f.truncate(2 << 30)
    started = time.perf_counter()

    def refuse():
        with pytest.raises(groom.GroomError, match="not a HAIR file"):
            groom.load(zeros)

    peak = _peak_bytes(refuse)
    assert time.perf_counter() - started < 1.0 and peak < 1 << 20
    tfx = tmp_path / "zeros.tfx"
    strands, per = 1 << 16, 32
    with open(tfx, "wb") as f:
        f.write(_tfx4_header(strands, per))
        f.truncate(groom.TFX4_HEADER + strands * per * 16)
    with pytest.raises(groom.GroomError, match=r"strand 0 has zero length .*\(65535 more bad strands\)"):
        groom.load(tfx)
    with pytest.raises(groom.GroomError, match="none of its 65536 strands"):
        groom.load(tfx, skip_bad=True)
    fifo = tmp_path / "pipe.tfx"
    os.mkfifo(fifo)
    with pytest.raises(groom.GroomError, match="not a regular file"):
        groom.load(fifo)


def test_a_strand_too_short_for_its_groom_is_named_not_failed_on_later():
    """1e-30 long beside a groom of ~1: refused by the reader (it passed, then shells.py
    failed on it); a groom at 1e-4 scale still loads."""
    good = [np.array([[i, 0, 0], [i, 0, 1.0]]) for i in range(3)]
    tiny = np.array([[0, 0, 0], [0, 0, 1e-30]])
    with pytest.raises(groom.GroomError, match="strand 3 is 1e-30 long, too short"):
        groom.from_strands([*good, tiny])
    assert groom.from_strands([*good, tiny], skip_bad=True).skipped == 1
    small = groom.from_strands([s * 1e-4 for s in good])
    assert small.strand_count == 3
