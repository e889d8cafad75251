"""bpy tier: maps, material and handlers of the on-line phase, driven as a user would."""

import importlib
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from hrir import synthetic  # noqa: E402


def object_from_groom(context, g):
    """The extension's own Curves writer (the addon fixture made `satf_hair` importable)."""
    from satf_hair.operators.adapters.curves import object_from_groom as make

    return make(context, g)


pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def groom_object(strands=150, points=10):
    g = synthetic.scalp_groom(strands, points, seed=4)
    obj = object_from_groom(bpy.context, g)
    scene = bpy.context.scene
    scene.camera.location = (0.0, -1.2, 0.1)
    scene.camera.rotation_euler = (1.5, 0.0, 0.0)
    bpy.context.view_layer.update()
    return obj


def state(addon, obj):
    return addon.operators.live.session.state_of(obj)


def test_build_makes_maps_material_and_light_properties(addon):
    obj = groom_object()
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    key = obj.satf.groom_key
    mat = bpy.data.materials[f"SATF Hair {key}"]
    assert mat.surface_render_method == "BLENDED" and mat.use_backface_culling
    opacity = bpy.data.images[f"SATF opacity {key}"]
    px = np.empty(opacity.size[0] * opacity.size[1] * 4, np.float32)
    opacity.pixels.foreach_get(px)
    assert 0.0 < px[0::4].max() <= 1.0 and np.isfinite(px).all()  # α of eq. 14 is in the red channel
    scene = bpy.context.scene
    assert tuple(scene[f"satf_{key}_l0_flags"]) == (0.0, 1.0, 1.0)  # the default point light: slot 0, shadows on
    assert not obj.visible_camera and obj.visible_shadow  # the shells stand in; the curves cast the shadow
    assert all(not o.visible_shadow for o in obj.satf.shells_collection.objects)  # the maps hold theirs
    obj.satf.hair_casts_shadows = False
    assert obj.hide_render  # no caster: the curves leave renders
    obj.satf.hair_casts_shadows = True
    assert not obj.hide_render and not obj.visible_camera


def test_maps_refresh_only_when_camera_or_lights_change(addon):
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    st = state(addon, obj)
    scene = bpy.context.scene
    online = addon.operators.live.online
    assert not online.refresh(scene, obj)  # nothing moved since the build
    scene.camera.location.x += 0.05
    bpy.context.view_layer.update()  # the depsgraph handler refreshes
    first = st.last
    assert not online.refresh(scene, obj) and first is st.last
    light = next(o for o in scene.objects if o.type == "LIGHT")
    updates = st.updates
    light.location.z += 0.1
    bpy.context.view_layer.update()  # a moved lamp: the handler remakes the maps
    assert st.updates == updates + 1
    scene.frame_set(scene.frame_current + 1)  # before each frame: static scene, no work
    assert not online.refresh(scene, obj)


def test_lamp_colour_and_strength_change_the_material_not_the_maps(addon):
    """Only the light properties read them: a colour change remade every map before."""
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    st, scene, online = state(addon, obj), bpy.context.scene, addon.operators.live.online
    updates = st.updates
    light = next(o for o in scene.objects if o.type == "LIGHT")
    light.data.energy *= 2.0
    light.data.color = (1.0, 0.5, 0.25)
    assert not online.refresh(scene, obj) and st.updates == updates
    col = tuple(scene[f"satf_{obj.satf.groom_key}_l0_col"])
    assert col == pytest.approx(tuple(np.array([1.0, 0.5, 0.25]) * light.data.energy))


def test_changing_a_lamp_type_in_place_remakes_the_maps_and_the_sun_flag(addon):
    """The same transform, another kind: it was not in the maps' key, so maps and flag went stale."""
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    st, scene, online = state(addon, obj), bpy.context.scene, addon.operators.live.online
    key = obj.satf.groom_key
    light = next(o for o in scene.objects if o.type == "LIGHT")
    assert scene[f"satf_{key}_l0_flags"][0] == 0.0
    updates = st.updates
    light.data.type = "SUN"
    light.data.energy = 3.0
    assert online.refresh(scene, obj) and st.updates == updates + 1
    assert scene[f"satf_{key}_l0_flags"][0] == 1.0


def test_a_negative_lamp_is_left_out_with_a_message_and_the_rest_still_lights(addon, capsys):
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    scene, online = bpy.context.scene, addon.operators.live.online
    bpy.ops.object.light_add(type="SUN", location=(0, -2, 2))
    bad = bpy.context.active_object
    bad.name = "Negative"
    bad.data.energy = -5.0
    online.refresh(scene, obj, force=True)
    st = state(addon, obj)
    assert any("'Negative'" in w and "negative" in w for w in st.warnings)
    assert "'Negative': strength -5.0 is negative" in capsys.readouterr().out
    assert [li.name for li in st.plan.lights] == ["Light"]  # the default lamp still lights the hair


def hair_material(addon, obj, **inputs):
    """The curves' own Principled Hair (demo's: Chiang by melanin), inputs set by name."""
    importlib.import_module("satf_hair.operators.jobs.demo").principled_hair_material(obj)
    node = next(n for n in obj.data.materials[0].node_tree.nodes if n.bl_idname == "ShaderNodeBsdfHairPrincipled")
    for name, value in inputs.items():
        node.inputs[name].default_value = value
    return node


def test_a_material_edit_reaches_the_shells_without_remaking_maps(addon):
    """The curves' Principled Hair is what the shells shade with: an edit in it (a
    Shader Editor change, or a script's, then refresh_maps) writes the shells'
    material values and slice image, and the maps stay as they are."""
    from hrir import fibre

    obj = groom_object()
    node = hair_material(addon, obj)
    bpy.ops.satf.build_clusters()
    st = state(addon, obj)
    last = st.last
    mat = bpy.data.materials[f"SATF Hair {obj.satf.groom_key}"]
    nodes = mat.node_tree.nodes
    assert nodes["v_R"].outputs[0].default_value == pytest.approx(float(fibre.variance(0.3)), rel=1e-6)
    image = addon.operators.adapters.material.fibre_image_of(mat)
    before = np.empty(len(image.pixels), np.float32)
    image.pixels.foreach_get(before)
    node.inputs["Roughness"].default_value = 0.6
    node.inputs["Melanin"].default_value = 0.2  # blonde: less absorption
    assert bpy.ops.satf.refresh_maps() == {"FINISHED"}
    assert nodes["v_R"].outputs[0].default_value == pytest.approx(float(fibre.variance(0.6)), rel=1e-6)
    after = np.empty(len(image.pixels), np.float32)
    image.pixels.foreach_get(after)
    assert after.reshape(-1, 4)[:, :3].sum() > before.reshape(-1, 4)[:, :3].sum()  # more light through
    assert st.last == last  # refresh_maps remade the same maps (the appearance is not in their key)
    last = st.last
    node.inputs["Roughness"].default_value = 0.2  # the depsgraph's handler, as in the UI
    bpy.context.view_layer.update()
    assert nodes["v_R"].outputs[0].default_value == pytest.approx(float(fibre.variance(0.2)), rel=1e-6)
    assert st.last is last  # the maps were not remade
    # blonde holds dual scattering's local term; Single Scattering writes the fibre's own slice, maps kept
    look = obj.satf.appearance()
    assert look.slice() is not look.fibre_slice()  # it holds the local term
    np.testing.assert_array_equal(pixels(image), look.slice().packed().ravel())
    obj.satf.scattering = "single"
    np.testing.assert_array_equal(pixels(image), look.fibre_slice().packed().ravel())
    assert st.last is last
    assert any(d.effect == "dual scattering" and not d.runs for d in st.plan.decisions)
    obj.satf.kappa = 0.5  # a map setting: remade
    assert st.last is not last


def pixels(image) -> np.ndarray:
    out = np.empty(len(image.pixels), np.float32)
    image.pixels.foreach_get(out)
    return out


def test_the_panel_says_what_the_shells_shade_with(addon):
    """A plain Principled BSDF on the curves: the panel names it and the fallback."""
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    mat = bpy.data.materials.new("Skin")
    obj.data.materials.append(mat)
    hair_material_module = importlib.import_module("satf_hair.operators.adapters.hair_material")
    reading = hair_material_module.read(obj)
    notes = hair_material_module.notes_of(obj, reading)
    assert reading.fallback and any("Principled BSDF" in n and "default Principled Hair" in n for n in notes)


def test_see_through_clears_the_far_sides_and_drops_their_global_shadow(addon):
    obj = groom_object()
    light = next(o for o in bpy.context.scene.objects if o.type == "LIGHT")
    light.location = (0.5, -3.0, 2.0)  # on the camera's side: in front of the hair
    bpy.ops.satf.build_clusters()
    st = state(addon, obj)
    mat = bpy.data.materials[f"SATF Hair {obj.satf.groom_key}"]
    assert mat.node_tree.nodes["see_through"].outputs[0].default_value == 1.0
    assert st.plan.through == frozenset({0})  # the far sides lie in the near sides' shadow
    last = st.last
    obj.satf.see_through = False  # the paper's near side only: a map setting
    assert mat.node_tree.nodes["see_through"].outputs[0].default_value == 0.0
    assert st.plan.through == frozenset() and st.last is not last  # the light is in front: eq. 12 suffices
    mesh = next(iter(obj.satf.shells_collection.objects)).data
    assert {"satf_normal", "satf_spread", "satf_far"} <= set(mesh.attributes.keys())


def test_refresh_reports_the_planners_decisions(addon, capfd):
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    for light in [o for o in bpy.context.scene.objects if o.type == "LIGHT"]:
        light.data.use_shadow = False
    bpy.context.scene.world = None  # the default world's grey light would ask for the self-shadow map
    assert bpy.ops.satf.refresh_maps() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "self-shadow map: off (no simulated light casts shadows)" in out
    assert state(addon, obj).plan.shadow is False


def test_remove_shells_restores_the_curves_in_renders(addon):
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    key = obj.satf.groom_key
    assert bpy.ops.satf.remove_shells() == {"FINISHED"}
    assert not obj.hide_render and obj.visible_camera and obj.satf.shells_collection is None
    assert f"SATF Hair {key}" not in bpy.data.materials and f"SATF opacity {key}" not in bpy.data.images
    assert not any(c.name.startswith("SATF Shells") for c in bpy.data.collections)
    assert bpy.ops.satf.remove_shells() == {"CANCELLED"}  # a warning: nothing to remove


def test_no_camera_builds_shells_and_says_the_maps_wait(addon, capfd):
    obj = groom_object()
    bpy.data.objects.remove(bpy.context.scene.camera)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert "no camera" in "".join(capfd.readouterr())
    assert obj.satf.shells_collection is not None


def test_maps_come_back_after_the_file_is_saved_and_opened(addon, tmp_path):
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    key = obj.satf.groom_key
    path = tmp_path / "groom.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(app_template="")
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert addon.operators.live.session.state_of(bpy.data.objects["Hair"]) is None  # a new session
    packed = bpy.data.images[f"SATF opacity {key}"]
    assert packed.packed_file is not None and packed.is_float  # the last maps travel in the file, as EXR
    saved = np.empty(packed.size[0] * packed.size[1] * 4, np.float32)
    packed.pixels.foreach_get(saved)
    assert saved[0::4].max() > 0.0
    bpy.context.scene.camera.location.z += 0.01
    bpy.context.view_layer.update()  # the handler restores the shells' arrays and remakes the maps
    obj = bpy.data.objects["Hair"]
    assert addon.operators.live.session.state_of(obj) is not None
    opacity = bpy.data.images[f"SATF opacity {key}"]
    px = np.empty(opacity.size[0] * opacity.size[1] * 4, np.float32)
    opacity.pixels.foreach_get(px)
    assert px[0::4].max() > 0.0
    mat = bpy.data.materials[f"SATF Hair {key}"]
    assert {n.image.name for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"} == {
        f"SATF opacity {key}",  # one light: its reflectance is the opacity image's A (hrir.satf.Images)
        f"SATF fibre {key}",  # the fibre's slice, sampled by hand (operators/adapters/material.py)
    }


def opacity_pixels(key):
    image = bpy.data.images[f"SATF opacity {key}"]
    px = np.empty(image.size[0] * image.size[1] * 4, np.float32)
    image.pixels.foreach_get(px)
    return px


@pytest.mark.parametrize("size", [64, 512])
def test_the_same_view_gives_the_same_maps_before_and_after_a_save(addon, tmp_path, size):
    """Issue 31 (a reopened file rendered up to 24/255 apart, its remade maps 20 % off
    the saved ones): the render camera's maps, made in the session that built the
    shells and again after the file is saved and opened, are the same to the bit,
    at a size where the clusters take coarser levels (64²) and at level 0 (512²)."""
    handlers = addon.operators.live.handlers
    obj = groom_object()
    bpy.context.scene.render.resolution_x = bpy.context.scene.render.resolution_y = size
    bpy.ops.satf.build_clusters()
    key = obj.satf.groom_key

    def render_maps():
        handlers.on_render_pre(bpy.context.scene)
        try:
            assert bpy.ops.satf.refresh_maps() == {"FINISHED"}
        finally:
            handlers.on_render_done()
        return opacity_pixels(key)

    before = render_maps()
    path = tmp_path / "groom.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(app_template="")
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert addon.operators.live.session.state_of(bpy.data.objects["Hair"]) is None  # a new session
    np.testing.assert_array_equal(opacity_pixels(key), before)  # the packed maps
    after = render_maps()
    assert (before[0::4] > 0).sum() > 0
    np.testing.assert_array_equal(after, before)


def test_moving_or_editing_the_hair_fits_the_shells_again(addon):
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    first = addon.operators.live.session.state_of(obj)
    bpy.context.view_layer.update()
    assert addon.operators.live.session.state_of(obj) is first  # nothing changed: no refit
    obj.location.z += 0.1
    bpy.context.view_layer.update()
    moved = addon.operators.live.session.state_of(obj)
    assert moved is not first  # the sector centres follow the hair
    np.testing.assert_allclose(moved.centre - first.centre, [0.0, 0.0, 0.1], atol=1e-5)
    assert moved.builder.sector_ids is first.builder.sector_ids  # a move keeps the DB neighbours
    # and equals a fit from scratch at the new place
    fresh = addon.operators.adapters.pipeline.build_for_object(bpy.context, obj)[2]
    np.testing.assert_allclose(moved.shells.positions, fresh.positions, atol=1e-5)
    pts = np.empty(len(obj.data.points) * 3, np.float32)
    obj.data.position_data.foreach_get("vector", pts)
    obj.data.position_data.foreach_set("vector", pts * 1.1)
    obj.data.update_tag()
    bpy.context.view_layer.update()
    refit = addon.operators.live.session.state_of(obj)
    assert refit is not moved
    made = sorted(obj.satf.shells_collection.objects, key=lambda o: o["satf_cluster"])
    assert len(made) == refit.shells.clusters
    for c, part in enumerate(made):  # new curves: the objects' meshes filled again with the refit's shells
        mesh = part["satf_level_0"]
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        world = np.array(part.matrix_world)
        co = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
        np.testing.assert_allclose(co, refit.shells.positions[c].reshape(-1, 3), atol=1e-5)


def test_a_refresh_that_changes_no_setting_leaves_the_material_untouched(addon):
    """Every refresh sets the material's appearance; one that changes no value writes none, so
    the material is not updated (an update re-evaluates every shell object: at 100 K strands
    most of a lamp drag's depsgraph update), and a changed value is still written."""
    obj = groom_object()
    node = hair_material(addon, obj)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    scene = bpy.context.scene
    updated = []

    def seen(_scene, depsgraph):
        updated.append({u.id.original.name for u in depsgraph.updates if isinstance(u.id, bpy.types.Material)})

    bpy.app.handlers.depsgraph_update_post.append(seen)
    try:
        bpy.context.view_layer.update()
        updated.clear()
        light = next(o for o in scene.objects if o.type == "LIGHT")
        light.location.z += 0.2  # new maps, the same appearance
        bpy.context.view_layer.update()
        assert updated and not set().union(*updated)
        updated.clear()
        node.inputs["Roughness"].default_value += 0.05  # the curves' material: the shells' value written
        bpy.context.view_layer.update()
        assert f"SATF Hair {obj.satf.groom_key}" in set().union(*updated)
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(seen)


def test_the_panels_draw_for_a_groom_with_shells(addon):
    obj = groom_object()
    bpy.ops.satf.build_clusters()
    shells_panel = addon.panels.shells

    class Layout:
        """Collects what a panel draws (a stand-in for bpy's UILayout, absent in background)."""

        def __init__(self):
            self.labels, self.props = [], []

        def column(self, **_):
            return self

        row = box = column

        def label(self, text="", **_):
            self.labels.append(text)

        def prop(self, data, name, **_):
            assert hasattr(data, name), name
            self.props.append(name)

        def operator(self, idname, **_):
            self.props.append(idname)

    layout = Layout()
    shells_panel.draw_shells(layout, obj)
    addon.panels.database.draw_database(layout, bpy.context.scene)
    assert any(t.startswith("Build: about") for t in layout.labels) and "satf.build_database" in layout.props
    assert "satf.build_clusters" in layout.props and "kappa" in layout.props
    assert any(t.startswith("Shaded as ") for t in layout.labels)
    # the planner's decisions: with the strands' radii each cluster shades itself in its global shadows
    assert any(t.startswith("self-shadow map: off (each cluster shades itself") for t in layout.labels)
    assert any(t.startswith("global shadow of ") for t in layout.labels)
    # the cost of the settings, before a build: the HSVs its shells have, and the last update's time
    hsvs = addon.operators.live.session.state_of(obj).shells.hsv_count
    assert f"{hsvs:,} HSVs" in next(t for t in layout.labels if "MiB a map" in t)
    assert any(t.startswith("Last update") for t in layout.labels)
    faces = next(t for t in layout.labels if "faces shown" in t)  # the level meshes' triangles
    assert faces.endswith(f"of {2 * hsvs:,} (level of detail)")
    st = addon.operators.live.session.state_of(obj)
    st.levels = np.full(st.shells.clusters, 2, np.uint8)
    layout = Layout()
    shells_panel.draw_shells(layout, obj)
    assert f"Clusters at levels 0 / 1 / 2: 0 / 0 / {st.shells.clusters}" in layout.labels
    obj.satf.max_clusters = 1
    layout = Layout()
    shells_panel.draw_shells(layout, obj)
    assert next(t for t in layout.labels if "MiB a map" in t).startswith("1 clusters")


def test_the_material_evaluates_only_the_planned_lights_and_terms(addon):
    """As many light terms as simulated lights (each costs every fragment);
    rebuilt only when that changes, not for a material edit."""
    obj = groom_object()
    node = hair_material(addon, obj)
    bpy.ops.satf.build_clusters()
    key = obj.satf.groom_key

    def groups():
        mat = bpy.data.materials[f"SATF Hair {key}"]
        nodes = mat.node_tree.nodes
        return [
            n.node_tree.name
            for n in nodes
            if n.bl_idname == "ShaderNodeGroup" and n.node_tree.name == "SATF Fibre Lamp"
        ]

    assert groups() == ["SATF Fibre Lamp"]  # the default scene's one lamp
    bpy.ops.object.light_add(type="SUN", location=(0, -2, 2))
    bpy.context.view_layer.update()
    assert groups() == ["SATF Fibre Lamp"] * 2
    mat = bpy.data.materials[f"SATF Hair {key}"]
    assert all(o.data.materials[0] == mat for o in obj.satf.shells_collection.objects)
    assert sum(m.name.startswith("SATF Hair") for m in bpy.data.materials) == 1  # the old ones are gone
    before = bpy.data.materials[f"SATF Hair {key}"].as_pointer()
    node.inputs["Coat"].default_value = 0.6  # a material edit: same shape, no rebuild
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.refresh_maps() == {"FINISHED"}
    assert bpy.data.materials[f"SATF Hair {key}"].as_pointer() == before


def test_a_mesh_between_a_lamp_and_the_hair_shadows_it_and_follows_when_moved(addon):
    """A plate over the hair toward the sun darkens that light's reflectance map; with
    the plate out of shadows it does not; moving the plate remakes the maps."""
    obj = groom_object()
    scene, online = bpy.context.scene, addon.operators.live.online
    for o in [o for o in scene.objects if o.type in ("LIGHT", "MESH")]:
        bpy.data.objects.remove(o)
    bpy.ops.object.light_add(type="SUN", location=(0, 0, 3))
    bpy.context.active_object.data.energy = 3.0
    bpy.ops.mesh.primitive_plane_add(size=4.0, location=(0.0, 0.0, 1.5))
    plate = bpy.context.active_object
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    st = state(addon, obj)
    assert 0 in st.plan.occluded
    assert any("shadows of other objects from 'Sun': on" in str(d) for d in st.plan.decisions)

    def reflectance():  # light slot 0: the opacity image's A (hrir.satf.Images)
        img = bpy.data.images[addon.operators.live.session.image_names(obj.satf.groom_key)[1]]
        px = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(px)
        return float(px[3::4].sum())

    shadowed = reflectance()
    plate.visible_shadow = False
    online.refresh(scene, obj, force=True)
    free = reflectance()
    assert free > 0 and shadowed < 0.05 * free  # the plate covers the whole groom
    plate.visible_shadow = True
    online.refresh(scene, obj, force=True)
    updates = st.updates
    plate.location.x += 10.0  # moved away: a new occluder digest, new maps, the light back
    bpy.context.view_layer.update()
    assert state(addon, obj).updates == updates + 1
    assert reflectance() == pytest.approx(free, rel=1e-5)


def test_lamps_at_the_edge_of_their_settings_are_said_and_still_render(addon):
    """A spot of 180°, an area of size 0, a lamp of zero strength: one line each in
    the panel and the log; the maps stay finite."""
    obj = groom_object()
    bpy.ops.object.light_add(type="SPOT", location=(0, -2, 1))
    bpy.context.active_object.data.spot_size = math.pi
    bpy.ops.object.light_add(type="AREA", location=(0, -2, 1))
    bpy.context.active_object.data.size = 0.0
    bpy.ops.object.light_add(type="POINT", location=(0, -2, 1))
    bpy.context.active_object.data.energy = 0.0
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    st = state(addon, obj)
    said = " | ".join(st.warnings)
    assert "180°" in said and "size 0" in said and "lights nothing" in said
    for name in addon.operators.live.session.image_names(obj.satf.groom_key):
        img = bpy.data.images[name]
        px = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(px)
        assert np.isfinite(px).all()


def _levels_shown(obj):
    """Per cluster object: which of its level meshes it shows (satf_level_N), and the faces drawn."""
    shown, faces = [], 0
    for o in obj.satf.shells_collection.objects:
        levels = [n for n in range(3) if o.get(f"satf_level_{n}") == o.data]
        assert len(levels) == 1, o.name
        shown.append(levels[0])
        faces += len(o.data.polygons)
    return shown, faces


def test_the_meshes_follow_the_level_of_detail_and_are_kept_with_the_file(addon, tmp_path):
    """Issue 13: the triangle count follows the screen as the maps' work does. Near (1080p) every
    cluster shows its fine mesh; at 64 x 64 its sections are a pixel long and each object shows
    its every-4th-section mesh (a quarter of the faces) — in the refresh a render runs too; the
    level meshes are saved with the file and removed with the shells; Level of Detail off puts
    the fine meshes back."""
    obj = groom_object()
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 1920, 1080
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    st, hsvs = state(addon, obj), state(addon, obj).shells.hsv_count
    shown, faces = _levels_shown(obj)
    assert set(shown) == {0} and faces == 2 * hsvs == st.shown  # two-sided
    scene.render.resolution_x = scene.render.resolution_y = 64
    bpy.context.view_layer.update()  # the handler remakes the maps for the smaller view
    shown, faces = _levels_shown(obj)
    assert set(shown) == {2} and faces == st.shown and faces < hsvs  # a quarter of the sections (+ the last)
    assert st.levels.tolist() == shown
    scene.render.engine = addon.operators.adapters.material.eevee_engine()
    scene.render.filepath = str(tmp_path / "far.png")
    bpy.ops.render.render(write_still=True)  # the render's refresh swaps meshes in render_pre: no crash
    assert (tmp_path / "far.png").exists()
    path = tmp_path / "lod.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["Hair"]
    assert _levels_shown(obj)[0] == shown  # the levels' meshes travel in the file
    obj.satf.level_of_detail = False
    bpy.context.view_layer.update()  # the handler (a new session: restored first) remakes maps and meshes
    shown, faces = _levels_shown(obj)
    assert set(shown) == {0} and faces == 2 * hsvs
    meshes = {m.name for m in bpy.data.meshes if m.name.startswith("SATF Shells")}
    assert len(meshes) == 3 * len(shown)
    assert bpy.ops.satf.remove_shells() == {"FINISHED"}
    assert not [m for m in bpy.data.meshes if m.name.startswith("SATF Shells")]  # no orphan level left


def test_after_an_undo_the_objects_show_their_maps_level_again(addon):
    """An undo restores the objects as they were at its step, possibly with another level's mesh;
    the maps' key has not changed, so no update runs, but the next refresh points every object
    at its maps' level again (handlers.on_undo marks the meshes stale)."""
    obj = groom_object()
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = 64
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    st = state(addon, obj)
    assert set(_levels_shown(obj)[0]) == {2}
    for o in obj.satf.shells_collection.objects:  # what an undo to before the last refresh would leave
        o.data = o["satf_level_0"]
    updates = st.updates
    addon.operators.live.handlers.on_undo()
    assert not addon.operators.live.online.refresh(scene, obj)  # the same key: no new maps
    assert st.updates == updates and set(_levels_shown(obj)[0]) == {2}


def test_a_cluster_out_of_view_keeps_its_level_with_its_maps(addon):
    """Maps.culled clusters kept their texels, so they keep the level those were made at; the
    rest take this update's (none without a level of detail: all at 0)."""
    import dataclasses

    from hrir import satf

    levels_now = addon.operators.live.online._levels_now
    maps = satf.Maps(np.zeros((2, 2), np.float32), [], None, [], 0.0, 0, {})
    before = np.array([2, 2, 1, 0], np.uint8)
    made = dataclasses.replace(maps, cluster_levels=np.array([0, 1, 2, 2], np.uint8))
    culled = dataclasses.replace(made, culled=np.array([True, False, True, False]))
    assert levels_now(before, made, 4).tolist() == [0, 1, 2, 2]
    assert levels_now(before, culled, 4).tolist() == [2, 1, 1, 2]
    assert levels_now(None, culled, 4).tolist() == [0, 1, 2, 2]  # nothing known before: as made
    assert levels_now(before, maps, 4).tolist() == [0, 0, 0, 0]


def test_a_fine_mesh_edited_by_hand_is_named_when_a_level_cannot_be_made_from_it(addon):
    """The level meshes are made from the fine mesh's vertices; one with other vertices (edited by
    hand) is refused by name, and the object keeps the mesh it shows."""
    obj = groom_object()
    obj.satf.level_of_detail = False  # no level meshes made with the shells
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    part = next(iter(obj.satf.shells_collection.objects))
    assert part.get("satf_level_1") is None
    fine = part.data
    fine.vertices.add(1)
    with pytest.raises(ValueError, match=fine.name):
        addon.operators.adapters.shell_mesh.level_of(part, state(addon, obj).shells, 1)
    assert part.data == fine and part.get("satf_level_1") is None
