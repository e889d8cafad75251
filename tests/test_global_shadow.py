"""Global shadows (NOTES §7.4): the hair between a sector and the light darkens it."""

import dataclasses

import numpy as np
import pytest

from hrir import cluster, global_shadow, groom, native, shells, synthetic
from hrir import db as hrir_db
from hrir.scene import Light


def two_bundles():
    """Two vertical bundles one behind the other along +x."""
    rng = np.random.default_rng(0)
    strands = []
    for x in (0.0, 3.0):
        for _ in range(40):
            o = rng.normal(0, 0.3, 2)
            z = np.linspace(0, 10, 16)
            strands.append(np.column_stack([x + o[0] + 0 * z, o[1] + 0 * z, z]))
    fit = cluster.build(groom.from_strands(strands), clusters=2)
    return fit, shells.build(fit, strand_width=0.1)


def test_the_bundle_nearer_the_light_shadows_the_other(small_params):
    _, out = two_bundles()
    gs = global_shadow.GlobalShadow(out, small_params)
    light = Light("SUN", direction=[1.0, 0.0, 0.0])  # travels +x: lights x = 0 first
    t = gs.transmittance(light, 0.6)
    assert np.isfinite(t).all() and (t > 0).all() and (t <= 1).all()
    x = gs.centres[:, 0].reshape(t.shape)
    near, far = t[x < 1.5], t[x > 1.5]
    assert near.mean() > far.mean() + 0.05  # the far bundle lies in the near one's shadow
    flipped = gs.transmittance(Light("SUN", direction=[-1.0, 0.0, 0.0]), 0.6)
    assert flipped[x > 1.5].mean() > flipped[x < 1.5].mean()
    np.testing.assert_array_equal(gs.transmittance(light, 0.0), 1.0)


def test_a_real_sized_groom_stays_finite(small_params):
    out = shells.build(cluster.build(synthetic.scalp_groom(400, 12), clusters=8))
    gs = global_shadow.GlobalShadow(out, small_params)
    for light in (Light("SUN", direction=[0.2, 0.3, -1.0]), Light("POINT", position=[0.0, 0.0, 2.0])):
        tau = gs.optical_depth(light)
        assert np.isfinite(tau).all() and (tau >= 0).all() and tau.shape == out.tau.shape[:-1]


def test_turning_the_hair_and_the_light_together_changes_nothing(small_params):
    """The grid is aligned with the light, so only the hair's pose relative to
    it matters (up to the grid's cell size, which follows the bounding box)."""
    _, out = two_bundles()
    light = Light("SUN", direction=[1.0, 0.2, -0.3])
    before = global_shadow.GlobalShadow(out, small_params).transmittance(light, 0.6)
    c, s = np.cos(0.7), np.sin(0.7)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    delta = np.eye(4)
    delta[:3, :3] = turn
    moved = shells.transformed(out, delta)
    after = global_shadow.GlobalShadow(moved, small_params).transmittance(
        Light("SUN", direction=turn @ light.direction), 0.6
    )
    assert np.abs(after - before).mean() < 0.02 and np.abs(after - before).max() < 0.15
    assert before.min() < 0.9  # there is a shadow to compare


def test_a_lights_transmittance_is_kept_for_the_next_view(small_params):
    """An orbit moves the camera, not the light: the transmittance toward a light is splatted once
    and kept (read-only, the same values as made afresh) for the last KEEP directions and k_shadow;
    a point light elsewhere on the same ray from the hair's centre has the same grid."""
    _, out = two_bundles()
    gs = global_shadow.GlobalShadow(out, small_params)
    sun = Light("SUN", direction=[1.0, 0.2, -0.3])
    first = gs.transmittance(sun, 0.6)
    assert gs.transmittance(sun, 0.6) is first and not first.flags.writeable
    np.testing.assert_array_equal(first, global_shadow.GlobalShadow(out, small_params).transmittance(sun, 0.6))
    assert gs.transmittance(sun, 0.3) is not first  # another k_shadow: made again
    towards = -sun.direction / np.linalg.norm(sun.direction)
    near, far = (Light("POINT", position=gs.centre + d * towards) for d in (5.0, 50.0))
    assert gs.transmittance(near, 0.6) is gs.transmittance(far, 0.6)
    others = [Light("SUN", direction=[1.0, -0.1 * n, -0.3]) for n in range(1, global_shadow.KEEP + 1)]
    for light in others:
        gs.transmittance(light, 0.6)
    assert gs.transmittance(sun, 0.6) is not first  # the oldest gone
    np.testing.assert_array_equal(gs.transmittance(sun, 0.6), first)


def test_the_worlds_directions_push_no_lamp_out(small_params):
    """The world's light sums a transmittance over many directions once (MapBuilder keeps the sum):
    those one-offs neither stay nor push out the lamps' kept transmittances."""
    _, out = two_bundles()
    gs = global_shadow.GlobalShadow(out, small_params)
    lamp = Light("SUN", direction=[1.0, 0.2, -0.3])
    kept = gs.transmittance(lamp, 0.6)
    for n in range(2 * global_shadow.KEEP):
        once = gs.transmittance(Light("SUN", direction=[0.3 * n - 1.0, 1.0, -0.5]), 0.6, keep=False)
        assert gs.transmittance(Light("SUN", direction=[0.3 * n - 1.0, 1.0, -0.5]), 0.6, keep=False) is not once
    assert gs.transmittance(lamp, 0.6) is kept
    assert gs.transmittance(lamp, 0.6, keep=False) is kept  # a kept one is handed out, and stays
    assert gs.transmittance(lamp, 0.6) is kept


@pytest.mark.parametrize("kind", ["SUN", "POINT"])
def test_the_native_depth_is_the_numpy_one_bit_for_bit(small_params, kind):
    """native/src/global_shadow.c repeats the numpy path's clips, corner order and sums."""
    out = shells.build(cluster.build(synthetic.scalp_groom(400, 12), clusters=8))
    gs = global_shadow.GlobalShadow(out, small_params)
    light = Light(kind, direction=[0.2, 0.3, -1.0], position=[0.3, -0.2, 1.5])
    fast, slow = gs.optical_depth(light, native=True), gs.optical_depth(light, native=False)
    assert fast.shape == slow.shape == out.tau.shape[:-1] and (slow > 0).any()
    np.testing.assert_array_equal(fast, slow)


def test_the_native_depth_refuses_bad_input_by_name():
    """Points outside the grid are clipped into it (as numpy's path); non-finite ones, absurd sizes
    and mismatched buffers are refused with their names."""
    pts, mass, out = np.full((3, 3), 0.5), np.ones(3), np.empty(3)
    grid = {"origin": np.zeros(3), "basis": np.eye(3), "half": 1.0, "h": 0.5, "volume": 0.125, "cells": 5}

    def depth(p=pts, m=mass, o=out, **changed):
        return native.shadow_depth(p, m, **{**grid, **changed}, out=o)

    assert np.isfinite(depth(pts * [1, 1, 100])).all()  # far above the grid: clipped into it, finite
    bad = pts.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="point 1"):
        depth(bad)
    with pytest.raises(ValueError, match="cells"):
        depth(cells=1)
    with pytest.raises(ValueError, match="cell size"):
        depth(h=0.0)
    with pytest.raises(ValueError, match="basis"):
        depth(basis=np.full((3, 3), np.inf))
    with pytest.raises(ValueError, match="mass"):
        depth(m=np.ones(2))
    assert len(depth(np.empty((0, 3)), np.empty(0), np.empty(0))) == 0


def test_a_sectors_own_cluster_is_left_out_of_its_global_shadow():
    """own_depth is grid_depth's splat restricted to each cluster, exactly (a grid a
    cluster, the slow way), so a sector's τ is the other clusters' mass alone;
    without radii (the DB's density model) nothing is left out."""
    gs = global_shadow
    g = synthetic.scalp_groom(400, 12, seed=1, radius=4e-4)
    out = shells.build(cluster.build(g, clusters=8))
    shadow = gs.GlobalShadow(out, hrir_db.PRESETS["draft"])
    sun = Light("SUN", direction=[0.3, 0.5, -1.0])
    w = shadow._towards(sun)
    u = np.cross(w, np.eye(3)[np.argmin(np.abs(w))])
    u /= np.linalg.norm(u)
    basis = np.stack([u, np.cross(w, u), w], axis=1)
    n, h = shadow.cells, 2 * shadow.half / (shadow.cells - 1)
    per = len(shadow.centres) // out.clusters
    own = gs.own_depth(shadow.centres, shadow.mass, per, shadow.centre, basis, shadow.half, h, n)
    for c in range(out.clusters):
        part = slice(c * per, (c + 1) * per)
        alone = gs.grid_depth(shadow.centres[part], shadow.mass[part], shadow.centre, basis, shadow.half, h, n, False)
        np.testing.assert_allclose(own[part], alone, rtol=1e-12, atol=1e-12)
    total = gs.grid_depth(shadow.centres, shadow.mass, shadow.centre, basis, shadow.half, h, n)
    assert own.max() > 0.1 * total.max()  # a cluster's own share is large: it was counted twice with eq. 12
    np.testing.assert_allclose(shadow.optical_depth(sun).ravel(), np.maximum(total - own, 0.0), atol=1e-12)
    assert (
        shadow.own_out
        and not gs.GlobalShadow(dataclasses.replace(out, optical_depth=None), hrir_db.PRESETS["draft"]).own_out
    )


def test_the_stretch_the_eyes_ray_shares_is_half_a_cell_over_sin_psi_in_front_less_the_cells_own():
    w = np.array([0.0, 0.0, 1.0])
    views = np.array([[np.sin(a), 0.0, np.cos(a)] for a in np.radians([0.0, 10.0, 30.0, 89.0, 90.0, 120.0, 180.0])])
    got = global_shadow.shared_stretch(w, views, 2.0, 50.0)
    want = [50.0, *(1.0 / np.sin(np.radians([10.0, 30.0, 89.0])) - 1.0), 0, 0, 0]  # half a cell = 1: left out already
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    assert np.all(np.isfinite(got))


def test_where_eq_12_does_not_run_every_cluster_shades_and_the_eyes_stretch_is_skipped():
    """shared: the grid keeps each sector's own cluster (τ ≥ the left-out one's), the
    eye behind the sector (ψ ≥ 90°) reads it at the centre, the eye beside the
    light reads it further on (less), and the transmittance is exp(−k τ) of it."""
    g = synthetic.scalp_groom(400, 12, seed=1, radius=4e-4)
    out = shells.build(cluster.build(g, clusters=8))
    shadow = global_shadow.GlobalShadow(out, hrir_db.PRESETS["draft"])
    sun = Light("SUN", direction=[0.3, 0.5, -1.0])
    left_out = shadow.optical_depth(sun)
    w = shadow._towards(sun)
    behind = np.broadcast_to(-w, (*shadow.shape, 3))
    beside = np.broadcast_to(w + 0.2 * np.cross(w, [1.0, 0.0, 0.0]), (*shadow.shape, 3))
    beside = beside / np.linalg.norm(beside, axis=-1, keepdims=True)
    at_centre = shadow.seen_depth(sun)
    np.testing.assert_array_equal(shadow.seen_depth(sun, behind), at_centre)
    assert np.all(at_centre >= left_out - 1e-9) and at_centre.sum() > left_out.sum()
    skipped = shadow.seen_depth(sun, beside)
    assert np.all(np.isfinite(skipped)) and skipped.sum() < 0.9 * at_centre.sum()
    np.testing.assert_allclose(
        shadow.transmittance(sun, 0.5, view=beside, shared=True), np.exp(-0.5 * skipped), rtol=1e-12
    )
    np.testing.assert_allclose(shadow.transmittance(sun, 0.5, shared=True), np.exp(-0.5 * at_centre), rtol=1e-12)
    np.testing.assert_allclose(shadow.transmittance(sun, 0.5), np.exp(-0.5 * left_out), rtol=1e-12)  # not shared
