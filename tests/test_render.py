"""Third tier: a small real groom rendered by EEVEE through the extension, against
the CPU compositor (same maps, same camera and light) and against Cycles with
the Principled Hair BSDF on the original curves, compared with OpenImageIO.

Thresholds, measured on this project's machine (Mesa software GL):
- EEVEE vs the CPU compositor, both scaled by the compositor's brightest pixel:
  PSNR ≥ 30 dB on RGB and on coverage (measured 35 / 33 dB at 128²), and the
  hair's mean brightness, which the PSNR let slip by 30 % while EEVEE's
  mipmaps filtered the maps (test_eevee_brightness_matches_the_cpu_compositor_when_minified:
  the material samples them bilinearly itself now).
- Coverage (mean α) within 5 %: the shells, culling and eq. 14 agree.
- Cycles renders another hair model (Chiang et al.'s Principled Hair on the
  strands themselves, not shells): only the footprint and the hue are expected
  to agree. Silhouette IoU ≥ 0.6 (measured ~0.8) and the mean colours'
  directions within 10° (both the same brown); brightness is reported, not
  asserted (bench colour measures it against Cycles, case by case).
"""

import importlib
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
oiio = pytest.importorskip("OpenImageIO")

from hrir import composite, synthetic  # noqa: E402
from hrir import groom as hrir_groom  # noqa: E402


def object_from_groom(context, g):
    """The extension's own Curves writer (the addon fixture made `satf_hair` importable)."""
    from satf_hair.operators.adapters.curves import object_from_groom as make

    return make(context, g)


pytestmark = [pytest.mark.bpy, pytest.mark.slow]
DATA = __import__("pathlib").Path(__file__).resolve().parents[2] / "shared" / "data" / "tressfx" / "ponytail_tail.tfx"
SIZE = 128


def small_groom():
    return hrir_groom.load(DATA) if DATA.exists() else synthetic.scalp_groom(300, 16, length=0.3)


@pytest.fixture(scope="module")
def scene(addon, tmp_path_factory):
    from mathutils import Vector

    bpy.ops.wm.read_homefile(app_template="")
    sc = bpy.context.scene
    for o in list(sc.objects):
        if o.type in ("MESH", "LIGHT"):
            bpy.data.objects.remove(o)
    g = small_groom()
    obj = object_from_groom(bpy.context, g)
    lo, hi = g.bounds()
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    # the radius the curves render at, before the shells are built: they are as opaque as it (issue 29)
    radius = obj.data.attributes.new("radius", "FLOAT", "POINT")
    radius.data.foreach_set("value", np.full(len(obj.data.points), 1.5e-3 * size, np.float32))
    cam = sc.camera
    cam.data.clip_end = 100 * size
    cam.location = Vector(centre + np.array([0, -1.6 * size, 0.2 * size]))
    cam.rotation_euler = (Vector(centre) - cam.location).to_track_quat("-Z", "Y").to_euler()
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sc.collection.objects.link(sun)
    sun.data.energy = 3.0
    sun.rotation_euler = (0.8, 0.2, 0.5)
    sc.render.resolution_x = sc.render.resolution_y = SIZE
    sc.render.resolution_percentage = 100
    sc.render.film_transparent = True
    sc.render.filter_size = 0.0
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.world.color = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    return sc, obj, tmp_path_factory.mktemp("renders"), size


def render(sc, engine, folder, name):
    sc.render.engine = engine
    sc.render.filepath = str(folder / f"{name}.exr")
    bpy.ops.render.render(write_still=True)
    return oiio.ImageBuf(sc.render.filepath)


def compositor(addon, sc, obj):
    scene_read = addon.operators.adapters.scene_read
    st = addon.operators.live.session.state_of(obj)
    look = st.plan.appearance
    camera = scene_read.camera_of(sc)
    maps = st.builder.update_planned(camera, st.plan)
    return composite.render(
        st.shells, maps, camera, st.plan.lights, look, two_sided=obj.satf.see_through, world=st.plan.world
    )


def as_buf(pixels):
    buf = oiio.ImageBuf(oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], oiio.FLOAT))
    buf.set_pixels(oiio.ROI(0, pixels.shape[1], 0, pixels.shape[0], 0, 1, 0, pixels.shape[2]), pixels)
    return buf


def test_eevee_matches_the_cpu_compositor(addon, scene):
    sc, obj, folder, _ = scene
    sc.eevee.taa_render_samples = 1
    eevee = render(sc, addon.operators.adapters.material.eevee_engine(), folder, "eevee").get_pixels(oiio.FLOAT)
    cpu = compositor(addon, sc, obj)
    peak = float(cpu[..., :3].max())
    assert peak > 0 and eevee[..., 3].max() > 0.5  # something was drawn by both
    rgb = oiio.ImageBufAlgo.compare(as_buf(eevee[..., :3] / peak), as_buf(cpu[..., :3] / peak), 1.0, 1.0)
    cov = oiio.ImageBufAlgo.compare(as_buf(eevee[..., 3:]), as_buf(cpu[..., 3:]), 1.0, 1.0)
    print(f"EEVEE vs CPU compositor: PSNR rgb {rgb.PSNR:.1f} dB, coverage {cov.PSNR:.1f} dB")
    assert rgb.PSNR >= 30.0 and cov.PSNR >= 30.0
    assert math.isclose(eevee[..., 3].mean(), cpu[..., 3].mean(), rel_tol=0.05)


@pytest.mark.parametrize(("percent", "lowest"), [(100, 0.90), (40, 0.85)])
def test_eevee_brightness_matches_the_cpu_compositor_when_minified(addon, scene, percent, lowest):
    """The mean brightness of the hair (Σ premultiplied luminance ÷ Σ α), not only
    the PSNR: EEVEE mipmaps an Image node's Linear look-ups, and a minified
    cluster's then averaged its texels with the dead texels and padding around
    them, whose reflectance is 0. Measured EEVEE ÷ compositor at 400 / 100 / 40 %
    (512² / 128² / 51²): 0.94 / 0.88 / 0.74 with Linear look-ups (0.70 on the
    TressFX ponytail at 128² while the PSNR above stayed ≥ 30), 0.95 / 0.94 / 0.90
    with the material's own bilinear from Closest ones. What is left is the
    blended draw order (EEVEE sorts objects, not fragments: Dithered, order-free,
    reads 1.00 / 0.94 at 400 / 40 %) and, minified, sub-pixel coverage."""
    sc, obj, folder, _ = scene
    sc.render.resolution_percentage = percent
    try:
        sc.eevee.taa_render_samples = 4
        addon.operators.live.online.refresh(sc, obj, force=True)
        eevee = render(sc, addon.operators.adapters.material.eevee_engine(), folder, f"eevee-{percent}")
        eevee = eevee.get_pixels(oiio.FLOAT)
        cpu = compositor(addon, sc, obj)
        y = np.array([0.2126, 0.7152, 0.0722])
        mean = [float((im[..., :3] @ y).sum() / max(im[..., 3].sum(), 1e-9)) for im in (eevee, cpu)]
        print(f"{percent} %: EEVEE {mean[0]:.4g}, CPU compositor {mean[1]:.4g} (ratio {mean[0] / mean[1]:.3f})")
        assert mean[1] > 0 and lowest <= mean[0] / mean[1] <= 1.05
    finally:
        sc.render.resolution_percentage = 100


def test_cycles_principled_hair_agrees_in_footprint_and_hue(addon, scene):
    sc, obj, folder, _ = scene
    visibility = importlib.import_module("satf_hair.operators.adapters.visibility")
    visibility.render_plain_curves(obj, True)
    importlib.import_module("satf_hair.operators.jobs.demo").principled_hair_material(obj)
    sc.cycles.samples = 16
    sc.cycles.device = "CPU"
    cycles = render(sc, "CYCLES", folder, "cycles").get_pixels(oiio.FLOAT)
    visibility.render_plain_curves(obj, False)
    ours = compositor(addon, sc, obj)
    a, b = cycles[..., 3] > 0.05, ours[..., 3] > 0.05
    iou = (a & b).sum() / max((a | b).sum(), 1)
    mean_c, mean_o = cycles[..., :3][a | b].mean(0), ours[..., :3][a | b].mean(0)
    angle = math.degrees(math.acos(min(1.0, mean_c @ mean_o / (np.linalg.norm(mean_c) * np.linalg.norm(mean_o)))))
    print(f"Cycles vs ours: IoU {iou:.2f}, hue {angle:.1f} deg, brightness ratio {mean_c.sum() / mean_o.sum():.2f}")
    assert iou >= 0.6 and angle <= 10.0


def sky_texture(path, strength=1.0):
    """An equirectangular sky (brighter above, a warm band toward -y) as an EXR, and a
    world that reads it through a Mapping node turned 30° about z."""
    from hrir import world as hrir_world

    d, _ = hrir_world.equirect_directions(64, 128)
    sky = (0.2 + np.clip(d[..., 2:3], 0, 1)) * np.array([0.5, 0.6, 1.0]) + (d[..., 1:2] < -0.6) * [1.5, 0.9, 0.4]
    buf = as_buf(np.ascontiguousarray(sky, np.float32))
    assert buf.write(str(path))
    world = bpy.data.worlds.new("Sky")
    tree = world.node_tree if bpy.app.version >= (5, 0, 0) else (setattr(world, "use_nodes", True) or world.node_tree)
    background = tree.nodes.get("Background") or tree.nodes.new("ShaderNodeBackground")
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(str(path))
    mapping = tree.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(30))
    coords = tree.nodes.new("ShaderNodeTexCoord")
    tree.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    tree.links.new(env.outputs["Color"], background.inputs["Color"])
    background.inputs["Strength"].default_value = strength
    out = tree.nodes.get("World Output") or tree.nodes.new("ShaderNodeOutputWorld")
    tree.links.new(background.outputs[0], out.inputs["Surface"])
    return world


def test_eevee_shells_under_an_hdri_match_the_cpu_compositor(addon, scene):
    """The world's light (an environment texture through a Mapping node, no lamp):
    the material's SH term against the CPU compositor's, the same ≥ 30 dB as lamps."""
    sc, obj, folder, _ = scene
    old_world = sc.world
    sun = sc.objects["Sun"]
    sun.hide_render = True
    sun.hide_viewport = True
    sc.world = sky_texture(folder / "sky.exr", strength=1.5)
    try:
        bpy.context.view_layer.update()
        online = addon.operators.live.online
        online.refresh(sc, obj, force=True)
        st = addon.operators.live.session.state_of(obj)
        assert st.plan.world is not None and not st.plan.lights
        assert "sky.exr" in st.plan.world.source
        eevee = render(sc, addon.operators.adapters.material.eevee_engine(), folder, "eevee-sky").get_pixels(oiio.FLOAT)
        cpu = compositor(addon, sc, obj)
        scale = float(cpu[..., :3].max())
        assert scale > 0.01  # the world lights the hair (it rendered black before)
        rgb = oiio.ImageBufAlgo.compare(as_buf(eevee[..., :3] / scale), as_buf(cpu[..., :3] / scale), 1.0, 1.0)
        print(f"EEVEE vs CPU compositor under the sky: PSNR rgb {rgb.PSNR:.1f} dB")
        assert rgb.PSNR >= 30.0
    finally:
        sc.world = old_world
        sun.hide_render = sun.hide_viewport = False
        bpy.context.view_layer.update()


@pytest.mark.parametrize(
    ("kind", "settings"),
    [
        ("SPOT", {"spot_size": math.radians(50), "spot_blend": 0.6}),
        ("AREA", {"shape": "RECTANGLE", "size": 0.4, "size_y": 0.2}),
        ("POINT", {"shadow_soft_size": 0.1}),
    ],
)
def test_eevee_shells_match_the_cpu_compositor_for_every_lamp_kind(addon, scene, kind, settings):
    """Spot cone and blend, area size and facing, point falloff per pixel in the
    material as in the compositor (they only decided reach in the material before)."""
    from mathutils import Vector

    sc, obj, folder, size = scene
    sun = sc.objects["Sun"]
    sun.hide_render = sun.hide_viewport = True
    data = bpy.data.lights.new(kind, kind)
    for name, value in settings.items():
        setattr(data, name, value)
    data.energy = 40.0 * size * size
    lamp = bpy.data.objects.new(kind, data)
    sc.collection.objects.link(lamp)
    st = addon.operators.live.session.state_of(obj)
    centre = Vector(st.centre)
    lamp.location = centre + Vector((0.3 * size, -0.9 * size, 0.5 * size))
    lamp.rotation_euler = (centre - lamp.location).to_track_quat("-Z", "Y").to_euler()
    try:
        bpy.context.view_layer.update()
        addon.operators.live.online.refresh(sc, obj, force=True)
        assert [li.kind for li in st.plan.lights] == [kind]
        eevee = render(sc, addon.operators.adapters.material.eevee_engine(), folder, f"eevee-{kind}").get_pixels(
            oiio.FLOAT
        )
        cpu = compositor(addon, sc, obj)
        peak = float(cpu[..., :3].max())
        assert peak > 0
        rgb = oiio.ImageBufAlgo.compare(as_buf(eevee[..., :3] / peak), as_buf(cpu[..., :3] / peak), 1.0, 1.0)
        print(f"EEVEE vs CPU compositor, {kind}: PSNR rgb {rgb.PSNR:.1f} dB")
        assert rgb.PSNR >= 30.0
    finally:
        bpy.data.objects.remove(lamp)
        sun.hide_render = sun.hide_viewport = False
        bpy.context.view_layer.update()
