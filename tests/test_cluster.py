"""Clusters and the generalized-cylinder fit (NOTES §1–2, eq. 1–2): known cylinders
are fitted back, degenerate clusters stay finite."""

import math

import numpy as np
import pytest

from hrir import cluster, groom, synthetic

T = np.linspace(0.0, 1.0, 400)


def make_cluster(path, half_a, half_b, theta, strands=300, seed=0):
    """Strands spread uniformly over the ellipse {A, B, θ} around path(t), in the RMF of path."""
    rng = np.random.default_rng(seed)
    pos = path(T)
    tan = np.gradient(pos, T, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    r, s = cluster.rotation_minimizing_frames(pos, tan)
    v = np.sqrt(rng.random(strands))
    u = rng.uniform(0, 2 * np.pi, strands)
    a, b, th = half_a(T), half_b(T), theta(T)
    out = []
    for vj, uj in zip(v, u, strict=True):
        x = (a * vj * np.cos(th + uj))[:, None]
        y = (b * vj * np.sin(th + uj))[:, None]
        out.append(pos + x * r + y * s)
    return groom.from_strands(out)


STRAIGHT = lambda t: np.column_stack([0 * t, 0 * t, 10 * t])  # noqa: E731
ARC = lambda t: np.column_stack([10 * np.cos(1.5 * t), 10 * np.sin(1.5 * t), 0 * t])  # noqa: E731
HELIX = lambda t: np.column_stack([3 * np.cos(6 * t), 3 * np.sin(6 * t), 10 * t])  # noqa: E731
CASES = {
    "straight": (STRAIGHT, lambda t: 1.0 + 0 * t, lambda t: 0.5 + 0 * t, lambda t: 0.3 + 0 * t),
    "curved": (ARC, lambda t: 1.0 - 0.5 * t, lambda t: 0.4 + 0 * t, lambda t: 0.2 + 0 * t),
    "twisted": (STRAIGHT, lambda t: 1.0 + 0 * t, lambda t: 0.4 + 0 * t, lambda t: 2 * np.pi * t),
    "helical": (HELIX, lambda t: 0.6 + 0 * t, lambda t: 0.3 + 0 * t, lambda t: 0.5 + t),
}


@pytest.mark.parametrize("name", CASES)
def test_known_cylinders_are_fitted_back(name):
    path, half_a, half_b, theta = CASES[name]
    g = make_cluster(path, half_a, half_b, theta)
    fit = cluster.build(g, clusters=1)
    (cyl,) = fit.cylinders
    t = np.linspace(0.1, 0.9, 9)
    pos, _, _, _ = cyl.frame(t)
    length = np.linalg.norm(np.diff(path(T), axis=0), axis=1).sum()
    assert np.abs(pos - path(t)).max() < 0.02 * length  # T within 2 % of the length
    a, b, th = cyl.profile(t)
    np.testing.assert_allclose(a, half_a(t), rtol=0.1)  # half-axes within 10 %
    np.testing.assert_allclose(b, half_b(t), rtol=0.1)
    twist = th - (theta(t) - theta(0))  # θ(0) is absorbed by the strands' phases u
    assert np.abs(twist).max() < 0.1  # twist within 0.1 rad


def test_frames_do_not_flip_on_straight_or_inflecting_curves():
    s_curve = np.column_stack([T, np.sin(2 * np.pi * T) * 0.2, 0 * T])
    for path in (STRAIGHT(T), s_curve):
        tan = np.gradient(path, T, axis=0)
        tan /= np.linalg.norm(tan, axis=1, keepdims=True)
        r, _ = cluster.rotation_minimizing_frames(path, tan)
        assert (np.einsum("ij,ij->i", r[1:], r[:-1]) > 0.99).all()
        np.testing.assert_allclose(np.einsum("ij,ij->i", r, tan), 0, atol=1e-9)


def finite_cylinders(fit):
    for c in fit.cylinders:
        for arr in (c.trajectory, c.half_a, c.half_b, c.twist):
            assert np.isfinite(arr).all()
        a, b, _ = c.profile(np.linspace(0, 1, 11))
        assert (a > 0).all() and (b > 0).all()


def test_one_strand_per_cluster_and_coincident_strands():
    line = np.column_stack([0 * T[:20], 0 * T[:20], T[:20]])
    g = groom.from_strands([line + np.array([i, 0, 0]) for i in range(5)])
    finite_cylinders(cluster.build(g, clusters=5))
    g = groom.from_strands([line] * 6)
    fit = cluster.build(g, clusters=1)
    finite_cylinders(fit)


def test_u_turns_and_very_different_lengths():
    u = np.linspace(0, np.pi, 30)
    turn = np.column_stack([np.cos(u), np.sin(u), 0 * u])
    strands = [turn * (1 + 0.01 * k) for k in range(8)] + [turn[:3] * 0.05]
    finite_cylinders(cluster.build(groom.from_strands(strands), clusters=2))


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_scales_from_1e_minus_4_to_1e4(scale):
    path, half_a, half_b, theta = CASES["curved"]
    g = make_cluster(path, half_a, half_b, theta, strands=60)
    g = groom.from_arrays(g.points.astype(np.float64) * scale, g.offsets)
    (cyl,) = cluster.build(g, clusters=1).cylinders
    a, b, _ = cyl.profile([0.5])
    assert math.isclose(a[0] / scale, 0.75, rel_tol=0.15) and math.isclose(b[0] / scale, 0.4, rel_tol=0.15)


def test_clustering_is_deterministic_and_respects_counts():
    path, half_a, half_b, theta = CASES["straight"]
    g = groom.from_arrays(
        np.concatenate(
            [make_cluster(path, half_a, half_b, theta, 40, s).points + np.array([5 * s, 0, 0]) for s in range(3)]
        ),
        np.arange(121) * 400,
    )
    a = cluster.build(g, clusters=3, seed=1)
    b = cluster.build(g, clusters=3, seed=1)
    assert np.array_equal(a.labels, b.labels) and a.count == 3
    # the three bundles are found: each cluster holds one bundle's strands
    assert sorted(np.bincount(a.labels).tolist()) == [40, 40, 40]
    assert cluster.build(g, strands_per_cluster=60).count == 2
    with pytest.raises(ValueError, match="not both"):
        cluster.build(g, clusters=2, strands_per_cluster=3)


def test_rigid_copies_share_a_macro_cluster():
    strands = synthetic.rigid_copies(4)
    fit = cluster.build(groom.from_strands(strands), clusters=4)
    assert fit.macro.tolist() == [0, 0, 0, 0]
    # one fit shared: each member is the representative moved rigidly onto it
    t = np.linspace(0, 1, 7)
    rep_pos, _, rep_r, _ = fit.cylinders[0].frame(t)
    for c in range(1, 4):
        cyl = fit.cylinders[c]
        k = round(float(np.median(np.array(strands)[fit.members(c), 0, 0])) / 100)
        rot = synthetic.turn_z(k)
        pos, _, r, _ = cyl.frame(t)
        np.testing.assert_allclose(pos, rep_pos @ rot.T + [100 * k, 0, 0], atol=1e-4)
        np.testing.assert_allclose(r, rep_r @ rot.T, atol=1e-5)  # float32 strands
        for a, b in zip(cyl.profile(t), fit.cylinders[0].profile(t), strict=True):
            np.testing.assert_allclose(a, b)
    other = cluster.build(
        groom.from_strands(strands[:10] + [s * [1, 1, 2] + [50, 0, 0] for s in strands[:10]]), clusters=2
    )
    assert other.macro.tolist() == [0, 1]


def test_refit_keeps_membership_and_follows_the_moved_strands():
    g = synthetic.scalp_groom(600, 16, seed=1)
    first = cluster.build(g, clusters=12)
    moved = groom.from_arrays(g.points.astype(np.float64) * 1.05 + np.array([0.0, 0.0, 0.02]), g.offsets)
    again = cluster.refit(first, moved)
    assert np.array_equal(again.labels, first.labels) and again.count == first.count
    fresh = cluster.build(moved, clusters=12)
    assert np.array_equal(fresh.labels, first.labels)  # a uniform scale and shift keep the k-means result
    for a, b in zip(again.cylinders, fresh.cylinders, strict=True):
        np.testing.assert_allclose(a.trajectory, b.trajectory, atol=1e-9)
    with pytest.raises(ValueError, match="strands"):
        cluster.refit(first, synthetic.scalp_groom(10, 16))


def test_max_clusters_caps_and_none_lifts_the_cap():
    g = synthetic.scalp_groom(900, 8, seed=4)
    assert cluster.cluster_count(900, strands_per_cluster=25) == 36
    assert cluster.build(g, strands_per_cluster=25, max_clusters=10).count == 10
    assert cluster.cluster_count(100000) == cluster.MAX_CLUSTERS
    assert cluster.cluster_count(100000, max_clusters=None) == 4000
    with pytest.raises(ValueError, match="max_clusters"):
        cluster.cluster_count(100, strands_per_cluster=1, max_clusters=0)


def test_many_clusters_are_found_in_two_levels(monkeypatch):
    """Above DIRECT_KMEANS the k-means runs on √k groups, then inside each: about k
    clusters, none empty, every strand labelled, the same for a seed."""
    monkeypatch.setattr(cluster, "DIRECT_KMEANS", 20)
    g = synthetic.scalp_groom(1500, 8, seed=6)
    a = cluster.build(g, clusters=60)
    b = cluster.build(g, clusters=60)
    np.testing.assert_array_equal(a.labels, b.labels)
    sizes = np.bincount(a.labels)
    assert 50 <= a.count <= 70 and sizes.min() >= 1 and sizes.sum() == 1500
    assert a.count == len(sizes) == a.labels.max() + 1
