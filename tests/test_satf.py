"""The on-line maps (NOTES §7.1–7.2, eq. 6, 7) and self-shadow maps (eq. 12)."""

import numpy as np
import pytest

from hrir import cluster, satf, shadow, shells, synthetic
from hrir import db as hrir_db
from hrir.scene import Camera, Light


@pytest.fixture(scope="module")
def groom_shells():
    fit = cluster.build(synthetic.scalp_groom(400, 16, seed=2), clusters=6)
    return shells.build(fit, layers=3, sections=9, sectors=6)


CAMERA = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0])
SUN = Light("SUN", direction=[-0.3, 0.5, -1.0], name="Sun")


def test_azimuths_follow_the_sectors_s_and_t_axes(groom_shells):
    axes = satf.sector_axes(groom_shells)
    np.testing.assert_allclose(np.einsum("...i,...i->...", axes.e_s, axes.e_t), 0, atol=1e-9)
    for towards, want in ((axes.e_s, 0.0), (axes.e_t, np.pi / 2), (-axes.e_s, np.pi), (-axes.e_t, 1.5 * np.pi)):
        off = np.mod(satf.azimuths(axes, towards) - want + np.pi, 2 * np.pi) - np.pi
        np.testing.assert_allclose(off, 0, atol=1e-9)
    # e_t points outward: from the section's axis through the sector centre
    out = axes.centres - groom_shells.section_points[:, None, :, None]  # C x L x S x U, the geometry's order
    assert (np.einsum("...i,...i->...", out, axes.e_t) > 0).all()


def test_kappa_chooses_between_one_swept_record_and_two(groom_shells, online_db):
    builder = satf.MapBuilder(groom_shells, online_db)
    none = builder.update(CAMERA, [SUN], kappa=0.0)
    every = builder.update(CAMERA, [SUN], kappa=1e9)
    assert none.uniform == 0.0 and every.uniform == 1.0
    assert every.lookups == groom_shells.hsv_count  # one record per HSV
    assert none.lookups == groom_shells.tau[..., 0].size  # one per sector, shared by its two HSVs
    np.testing.assert_array_equal(satf.maps(groom_shells, online_db, CAMERA, [SUN], kappa=0.0).alpha, none.alpha)


def test_texels_hold_the_records_of_their_sectors(groom_shells, online_db):
    """κ = 0: an HSV's top row is its top sector's record, its bottom row its bottom sector's
    (the record the builder looks up for the sector: at its τ as hrir.coverage made it)."""
    builder = satf.MapBuilder(groom_shells, online_db)
    got = builder.update(CAMERA, [SUN], kappa=0.0, path_length=False)
    axes = satf.sector_axes(groom_shells)
    phi_v = satf.azimuths(axes, CAMERA.to_eye(axes.centres)).ravel()
    phi_l = satf.azimuths(axes, SUN.to_light(axes.centres)).ravel()
    _, a = online_db.blend(builder.sector_ids, builder.sector_w, phi_v, phi_l)
    p = online_db.params.pixels
    _, _, x0, y0 = shells.hsv_texels(groom_shells, p)
    sector = np.arange(phi_v.size).reshape(groom_shells.tau.shape[:-1])
    top, bottom = satf._hsv_pairs(sector)
    for h in np.random.default_rng(0).choice(groom_shells.hsv_count, 40, replace=False):
        cols = slice(x0[h], x0[h] + p)
        np.testing.assert_array_equal(got.alpha[y0[h], cols], a[top[h]])
        np.testing.assert_array_equal(got.alpha[y0[h] + 1, cols], a[bottom[h]])
        np.testing.assert_array_equal(got.reflectance[0][y0[h] + 1, cols], satf.lit_texels(a)[bottom[h]])


def test_uniform_hsvs_sweep_one_record_at_the_mean(groom_shells, online_db):
    """κ huge: every HSV is uniform and shows its one record at its mean parameters
    on its top row; its bottom row is the HSV above's top row (that one's record),
    the last section's its own again."""
    builder = satf.MapBuilder(groom_shells, online_db)
    got = builder.update(CAMERA, [SUN], kappa=1e9)
    axes = satf.sector_axes(groom_shells)
    phi_v = satf.azimuths(axes, CAMERA.to_eye(axes.centres)).ravel()
    phi_l = satf.azimuths(axes, SUN.to_light(axes.centres)).ravel()
    top, bottom = satf._hsv_pairs(np.arange(phi_v.size).reshape(groom_shells.tau.shape[:-1]))

    def mean(phi):
        return (phi[top] + 0.5 * satf._wrap(phi[bottom] - phi[top])).astype(np.float32)

    _, a = online_db.blend(builder.mean_ids, builder.mean_w, mean(phi_v), mean(phi_l))
    p, per = online_db.params.pixels, groom_shells.sectors
    _, _, x0, y0 = shells.hsv_texels(groom_shells, p)
    last = (np.arange(groom_shells.hsv_count) // per) % (groom_shells.sections - 1) == groom_shells.sections - 2
    for h in np.random.default_rng(1).choice(groom_shells.hsv_count, 60, replace=False):
        cols = slice(x0[h], x0[h] + p)
        np.testing.assert_array_equal(got.alpha[y0[h], cols], a[h])
        np.testing.assert_array_equal(got.alpha[y0[h] + 1, cols], a[h] if last[h] else a[h + per])


def test_rows_are_shared_by_the_hsvs_beside_them(groom_shells, online_db):
    """The atlas holds one texel row a sector: an HSV's bottom row is the top row
    of the HSV above it, so the atlas is sections (not 2 (sections − 1)) rows a tile."""
    p = online_db.params.pixels
    width, height, x0, y0 = shells.hsv_texels(groom_shells, p)
    cols, rows = groom_shells.atlas
    assert height == groom_shells.layers * rows * groom_shells.sections and width == cols * groom_shells.sectors * p
    per = groom_shells.sectors
    inner = (np.arange(groom_shells.hsv_count) // per) % (groom_shells.sections - 1) < groom_shells.sections - 2
    h = np.flatnonzero(inner)
    assert np.array_equal(y0[h + per], y0[h] + 1) and np.array_equal(x0[h + per], x0[h])
    texels = set(zip(y0.tolist(), x0.tolist(), strict=True)) | set(zip((y0 + 1).tolist(), x0.tolist(), strict=True))
    assert len(texels) == groom_shells.tau[..., 0].size  # one row a sector, none shared by two sectors
    uv = groom_shells.uv.reshape(groom_shells.hsv_count, 4, 2)
    np.testing.assert_allclose(uv[h + per, 0, 1], uv[h, 3, 1], atol=1e-7)  # the HSV above starts where this ends


def test_maps_are_finite_and_in_range_and_skip_what_is_not_asked(groom_shells, online_db):
    point = Light("POINT", position=[0.3, -0.2, 0.2], shadow=False, name="Point")
    builder = satf.MapBuilder(groom_shells, online_db)
    got = builder.update(CAMERA, [SUN, point])
    assert len(got.reflectance) == 2 and got.lights == ["Sun", "Point"] and got.shadow is not None
    for m in (got.alpha, got.shadow, *got.reflectance):
        assert np.isfinite(m).all() and (m >= 0).all()
    assert (got.alpha <= 1).all() and (got.shadow <= 1).all()
    dark = builder.update(CAMERA, [])
    assert dark.reflectance == [] and dark.shadow is None and dark.alpha.shape == got.alpha.shape
    unshadowed = builder.update(CAMERA, [point])
    assert unshadowed.shadow is None


def test_a_point_light_lights_each_sector_from_its_own_side(groom_shells):
    axes = satf.sector_axes(groom_shells)
    centre = axes.centres.reshape(-1, 3).mean(0)
    near = Light("POINT", position=centre)
    d = near.to_light(axes.centres)
    # toward the light from every sector: the directions differ, as they must
    assert np.linalg.norm(d.reshape(-1, 3) - d.reshape(-1, 3).mean(0), axis=1).max() > 0.5
    far_sun = SUN.to_light(axes.centres)
    assert np.ptp(far_sun.reshape(-1, 3), axis=0).max() == 0


def test_the_self_shadow_forms_of_eq_12():
    layers, h, w = 3, 2, 4
    alpha = np.zeros((layers * h, w), np.float32)
    alpha[0:h] = 0.2  # innermost
    alpha[h : 2 * h] = 0.5
    alpha[2 * h :] = 0.9  # outermost
    s = shadow.by_layer(shadow.self_shadow(alpha, layers, 0.8, "sum"), layers)
    np.testing.assert_allclose(s[2], 1.0)  # nothing outside the outermost layer
    np.testing.assert_allclose(s[1], 1 - 0.8 * 0.9, rtol=1e-6)
    np.testing.assert_allclose(s[0], 0.0)  # 1 − 0.8 (0.5 + 0.9) < 0: clamped
    p = shadow.by_layer(shadow.self_shadow(alpha, layers, 0.8, "product"), layers)
    np.testing.assert_allclose(p[2], 1.0)
    np.testing.assert_allclose(p[1], 1 - 0.8 * 0.9, rtol=1e-6)
    np.testing.assert_allclose(p[0], (1 - 0.8 * 0.9) * (1 - 0.8 * 0.5), rtol=1e-6)
    assert (p >= s - 1e-7).all()  # the product never shadows more than the clamped sum
    with pytest.raises(ValueError, match="shadow form"):
        shadow.self_shadow(alpha, layers, 0.8, "max")
    with pytest.raises(ValueError, match="k_shadow"):
        shadow.self_shadow(alpha, layers, np.nan)


def test_absurd_kappa_is_refused(groom_shells, online_db):
    with pytest.raises(ValueError, match="kappa"):
        satf.maps(groom_shells, online_db, CAMERA, [SUN], kappa=-1.0)


def test_oblique_views_see_more_opacity(groom_shells, online_db):
    builder = satf.MapBuilder(groom_shells, online_db)
    flat = builder.update(CAMERA, [SUN]).alpha
    longer = builder.update(CAMERA, [SUN], path_length=True).alpha
    assert (longer >= flat - 1e-6).all() and (longer <= 1).all() and longer.sum() > flat.sum()
    # alpha = 1 - (1 - alpha0)^(1/sin): the layer's optical depth grows by 1/sin
    grow = np.log1p(-np.minimum(longer, 1 - 1e-6)) / np.minimum(np.log1p(-np.minimum(flat, 1 - 1e-6)), -1e-12)
    seen = flat > 0.05
    assert (grow[seen] >= 1 - 1e-3).all() and (grow[seen] <= 5 + 1e-3).all()  # sin floored at 0.2


@pytest.mark.parametrize("toggles", [{}, {"shadows": False}, {"global_shadows": "off"}])
def test_a_planned_update_is_the_update_the_plan_describes(groom_shells, online_db, toggles):
    """update_planned passes the plan's lights, κ, k_shadow, shadow form, shadow
    decision, global-shadow lights and their k (MapBuilder.through_k) on, as
    the operators used to by hand."""
    from hrir import effects, global_shadow, lighting

    look = lighting.Appearance(kappa=0.2, k_shadow=0.4, shadow_form="product")
    plan = effects.plan([SUN], np.zeros(3), 1.0, look, effects.Toggles(**toggles), eye=CAMERA.position)
    builder = satf.MapBuilder(groom_shells, online_db)
    through = global_shadow.GlobalShadow(groom_shells, online_db.params, axes=builder.axes)
    got = builder.update_planned(CAMERA, plan, through)
    want = builder.update(
        CAMERA,
        [SUN],
        kappa=0.2,
        k_shadow=0.4,
        shadow_form="product",
        shadow=plan.shadow,
        through=through,
        through_lights=plan.through,
        through_k=builder.through_k(look),
    )
    np.testing.assert_array_equal(got.alpha, want.alpha)
    np.testing.assert_array_equal(got.reflectance[0], want.reflectance[0])
    assert (got.shadow is None) == (want.shadow is None) == (not plan.shadow)
    if want.shadow is not None:
        np.testing.assert_array_equal(got.shadow, want.shadow)


def test_the_builder_owns_its_global_shadow_and_drops_it_when_the_hair_moves():
    """update_planned makes the global shadow when the plan first needs it and keeps it;
    a moved builder makes a new one (the operator no longer reads the builder's parts)."""
    from hrir import cluster as hrir_cluster
    from hrir import effects
    from hrir import shells as hrir_shells

    g = synthetic.scalp_groom(60, 8, seed=2)
    out = hrir_shells.build(hrir_cluster.build(g, clusters=3), layers=2, sections=6, sectors=5)
    builder = satf.MapBuilder(out, hrir_db.build(hrir_db.PRESETS["draft"]))
    sun = Light("SUN", direction=[0.2, 0.3, -1.0])
    lo, hi = g.bounds()
    plan = effects.plan([sun], (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2)
    assert plan.through  # see-through clusters: global shadows for the casting sun
    camera = Camera.look_at([0.0, -3.0, 0.3], (lo + hi) / 2)
    builder.update_planned(camera, plan)
    made = builder.global_shadow
    builder.update_planned(camera, plan)
    assert builder.global_shadow is made
    assert builder.moved(out).global_shadow is not made
