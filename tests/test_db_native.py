"""The native tracer and DB against the numpy reference, and the hard cases of NOTES §5."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hrir import db, tracer

TOL = 1e-5  # float32 records of a float64 computation, both sides


def random_density(rng, grid, strands):
    centres = rng.random((strands, 2))
    widths = rng.uniform(0.02, 0.15, strands)
    return tracer.density_grid(grid, centres, widths), float(widths.mean()) if strands else 0.0


def test_records_match_the_numpy_reference(small_params, small_db):
    """Every record of the first samples equals the reference tracer's to 1e-5."""
    indices = list(range(12))
    ref = tracer.build_records(small_params, indices)
    got = small_db.records()[indices]
    assert np.abs(got - ref).max() < TOL


@pytest.mark.parametrize("seed", range(6))
def test_trace_of_random_sectors_matches_the_reference(seed):
    rng = np.random.default_rng(seed)
    params = db.DBParams(grid=int(rng.integers(2, 24)), pixels=int(rng.integers(1, 24)), phong_exponent=7.5)
    density, sigma = random_density(rng, params.grid, int(rng.integers(0, 10)))
    for _ in range(5):
        phi_v, phi_l = rng.uniform(-10, 10, 2)
        e, a = db.trace(params, density, sigma, phi_v, phi_l)
        re, ra = tracer.trace_record(params, density, sigma, phi_v, phi_l)
        assert np.abs(e - re).max() < TOL and np.abs(a - ra).max() < TOL


def test_samples_and_features_match_the_reference(small_params):
    for index in (0, 1, 7, 39, 12345):
        density, sigma, tau = db.sample(small_params, index)
        ref_density, ref_sigma = tracer.sample_sector(small_params, index)
        assert np.abs(density - ref_density).max() < 1e-12
        assert sigma == pytest.approx(ref_sigma, abs=1e-15)
        assert np.abs(tau - tracer.features(ref_density)).max() < 1e-6
        assert np.abs(db.features_of(density) - tau).max() < 1e-7


def test_db_features_are_the_samples_features(small_params, small_db):
    feats = small_db.features()
    for index in (0, 5, 39):
        assert np.abs(feats[index] - db.sample(small_params, index)[2]).max() < 1e-7


def test_build_is_bit_identical_whatever_the_thread_count(small_params, small_db):
    records = small_db.records()
    for threads in (1, 3):
        other = db.build(small_params, threads=threads)
        assert np.array_equal(other.records(), records)
        assert other.checksum == small_db.checksum


# --- hard cases (NOTES §5 and issue 2) ---------------------------------------------

P = db.DBParams(grid=12, pixels=10)


def finite_in_range(e, a):
    return np.isfinite(e).all() and np.isfinite(a).all() and (e >= 0).all() and ((a >= 0) & (a <= 1)).all()


def test_empty_sector_reflects_and_occludes_nothing():
    e, a = db.trace(P, np.zeros((12, 12)), 0.0, 0.4, 1.3)
    assert not e.any() and not a.any()
    assert db.features_of(np.zeros((12, 12))).tolist() == [0.0, 0.5, 0.5]


def test_saturated_sector_is_opaque_from_the_first_step():
    e, a = db.trace(P.replace(c_alpha=1e6), np.ones((12, 12)), 0.05, 0.4, 1.3)
    assert finite_in_range(e, a) and np.allclose(a, 1.0, atol=1e-6)
    re, _ = tracer.trace_record(P.replace(c_alpha=1e6), np.ones((12, 12)), 0.05, 0.4, 1.3)
    assert np.abs(e - re).max() < TOL


def test_flat_density_falls_back_to_the_diffuse_mean():
    e, a = db.trace(P, np.full((12, 12), 0.3), 0.05, 0.4, 1.3)
    assert finite_in_range(e, a)
    np.testing.assert_allclose(e / a, P.k_diffuse / math.pi, rtol=1e-5)


@pytest.mark.parametrize("phi", [0.0, math.pi / 4, math.pi / 2, math.pi, 5 * math.pi / 4, 3 * math.pi / 2])
def test_rays_along_axes_and_diagonals(phi):
    rng = np.random.default_rng(3)
    density, sigma = random_density(rng, 12, 5)
    e, a = db.trace(P, density, sigma, phi, phi + 1.0)
    assert finite_in_range(e, a) and a.max() > 0.05
    re, ra = tracer.trace_record(P, density, sigma, phi, phi + 1.0)
    assert np.abs(a - ra).max() < TOL and np.abs(e - re).max() < TOL


def test_phi_at_zero_and_two_pi_agree():
    density, sigma = random_density(np.random.default_rng(4), 12, 4)
    e0, a0 = db.trace(P, density, sigma, 0.0, 0.0)
    e1, a1 = db.trace(P, density, sigma, 2 * math.pi, 2 * math.pi)
    assert np.abs(e0 - e1).max() < 1e-6 and np.abs(a0 - a1).max() < 1e-6


def test_smallest_db_one_pixel_two_grid_one_sample_one_bin():
    tiny = db.build(db.DBParams(pixels=1, grid=2, samples=1, view_bins=1, light_bins=1))
    rec = tiny.records()
    assert rec.shape == (1, 1, 1, 2, 1) and np.isfinite(rec).all()
    e, a = tiny.lookup([[0.3, 0.1, 0.9]], 123.0, -77.0)
    assert e[0, 0] == rec[0, 0, 0, 0, 0] and a[0, 0] == rec[0, 0, 0, 1, 0]


@pytest.mark.parametrize("bins", [1, 2, 3])
def test_few_angle_bins(bins):
    d = db.build(db.DBParams(samples=8, view_bins=bins, light_bins=bins, pixels=4, grid=4))
    e, a = d.lookup(d.features(), np.linspace(-7, 7, 8), np.linspace(7, -7, 8))
    assert finite_in_range(e, a)


def test_no_nan_or_inf_in_any_record_and_alpha_in_range(small_db):
    rec = small_db.records()
    assert np.isfinite(rec).all()
    assert (rec[..., 1, :] >= 0).all() and (rec[..., 1, :] <= 1).all() and (rec[..., 0, :] >= 0).all()


def test_extreme_parameters_stay_finite():
    density, sigma = random_density(np.random.default_rng(5), 8, 3)
    for changes in (
        {"phong_exponent": 0.0},
        {"phong_exponent": 1e4},
        {"c_alpha": 1e-9},
        {"epsilon": 0.49},
        {"smooth_ratio": 10.0},
        {"smooth_ratio": 0.0},
        {"sigma_min": 1.0, "sigma_max": 1.0},
    ):
        params = db.DBParams(grid=8, pixels=8).replace(**changes)
        e, a = db.trace(params, density, min(sigma * 10, 1.0), 0.3, 2.0)
        assert finite_in_range(e, a), changes


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="transparent huge pages are Linux's")
def test_a_large_db_aligns_its_records_and_asks_for_huge_pages(tmp_path):
    """The default DB (31 MB): records at 128 bytes (a 64-byte row one cache line), built or
    loaded, and its memory advised for huge pages (its look-ups land anywhere in it)."""
    from satf_hair_native import _hrirdb

    if db.native.ext is not _hrirdb:
        pytest.skip("the numpy fallback is in use")
    built = db.build()
    path = tmp_path / "default.hrirdb"
    built.save(path)
    loaded = db.load(path)
    thp = Path("/sys/kernel/mm/transparent_hugepage/enabled")
    asked = thp.exists() and "[never]" not in thp.read_text()
    for d in (built, loaded):
        records = _hrirdb._lib.hrirdb_records(d._native._h)
        assert records % 128 == 0
        if asked:  # the mapping holding the records' middle carries the advice ("hg" in VmFlags)
            p = d.params
            middle = records + p.samples * p.view_bins * p.light_bins * 2 * p.pixels * 4 // 2
            assert "hg" in _vm_flags(middle).split()


def _vm_flags(address: int) -> str:
    """The VmFlags of this process's mapping that holds `address` (/proc/self/smaps)."""
    inside = False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split()[0]
        if "-" in head and ":" not in head:
            lo, hi = (int(x, 16) for x in head.split("-"))
            inside = lo <= address < hi
        elif inside and line.startswith("VmFlags:"):
            return line[len("VmFlags:") :]
    raise AssertionError(f"no mapping holds {address:#x}")
