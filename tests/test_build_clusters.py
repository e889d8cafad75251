"""bpy tier: satf.build_clusters on real Curves objects, as a user runs it."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from hrir import cluster, shells, synthetic  # noqa: E402
from hrir import groom as hrir_groom  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def curves_object(groom, name="Hair", location=(0.0, 0.0, 0.0)):
    """A hair Curves object holding the groom's strands, active and selected."""
    from satf_hair.operators.adapters.curves import object_from_groom

    obj = object_from_groom(bpy.context, groom, name)
    obj.location = location
    bpy.context.view_layer.update()
    return obj


def positions(obj) -> np.ndarray:
    out = np.empty(len(obj.data.points) * 3, np.float32)
    obj.data.position_data.foreach_get("vector", out)
    return out


def shell_objects(source):
    return list(source.satf.shells_collection.objects)


def test_operator_builds_what_the_api_builds():
    groom = synthetic.scalp_groom(300, 12, seed=1)
    obj = curves_object(groom, location=(1.0, 2.0, 3.0))
    obj.satf.strands_per_cluster = 30
    obj.satf.layers = 3
    before = positions(obj)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    made = sorted(shell_objects(obj), key=lambda o: o["satf_cluster"])
    # the same as the scripts' API on the same strands, moved by the object's matrix, at the radius
    # the curves render at: they have no `radius` attribute, so the render engines' default (issue 29)
    from satf_hair.operators.adapters.curves import DEFAULT_RADIUS

    moved = groom.points.astype(np.float64) + np.array([1.0, 2.0, 3.0])
    strands = hrir_groom.from_arrays(moved, groom.offsets, radii=np.full(len(moved), DEFAULT_RADIUS))
    direct = shells.build(cluster.build(strands, strands_per_cluster=30), layers=3)
    assert len(made) == direct.clusters  # one object per cluster, so EEVEE sorts clusters back to front
    fine = [o["satf_level_0"] for o in made]  # each object shows the level its maps were made at
    assert all(o.data in (o["satf_level_0"], o["satf_level_1"], o["satf_level_2"]) for o in made)
    assert sum(len(m.polygons) for m in fine) == 2 * direct.hsv_count  # near faces and far-side copies
    for c, (part, mesh) in enumerate(zip(made, fine, strict=True)):
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        world = np.array(part.matrix_world)
        co = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
        np.testing.assert_allclose(co, direct.positions[c].reshape(-1, 3), atol=1e-5)
        layer, far = (np.empty(len(mesh.polygons), np.int32) for _ in range(2))
        mesh.attributes["satf_layer"].data.foreach_get("value", layer)
        mesh.attributes["satf_far"].data.foreach_get("value", far)
        half = len(layer) // 2
        # far-side copies first, outermost layer first; then the near side, innermost first
        assert far[:half].all() and not far[half:].any()
        assert layer[:half].tolist() == sorted(layer[:half].tolist(), reverse=True)
        assert layer[half:].tolist() == sorted(layer[half:].tolist())
        loops = np.empty(len(mesh.loops), np.int32)
        mesh.loops.foreach_get("vertex_index", loops)
        corners = loops.reshape(-1, 4)
        # each copy is its near face wound the other way
        assert {tuple(f[::-1]) for f in corners[:half]} == {tuple(f) for f in corners[half:]}
        for name in ("satf_tangent", "satf_normal"):
            assert name in mesh.attributes
        assert mesh.uv_layers.get("UVMap") is not None
        assert mesh.materials[0].name.startswith("SATF Hair")
        assert part.parent == obj
    # the source's curves untouched
    np.testing.assert_array_equal(positions(obj), before)
    # moving the source moves the shells with it
    x = made[0].matrix_world.translation.x
    obj.location.x += 5.0
    bpy.context.view_layer.update()
    assert abs(made[0].matrix_world.translation.x - x - 5.0) < 1e-6


def test_every_level_mesh_has_the_outward_normals_at_every_corner():
    """The custom normals are the `satf_normal` attribute itself at each corner, on the far-side
    copies too (whose winding is reversed) and on every level's mesh. Through Blender's split
    normals (each corner's fan space) some corners of the two-sided faces bent by up to ~1.0."""
    from satf_hair.operators.adapters import shell_mesh

    obj = curves_object(synthetic.scalp_groom(200, 10, seed=2))
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    if not shell_mesh._FREE_NORMALS[0]:
        pytest.skip("this Blender has no free custom normals")
    for part in shell_objects(obj):
        for key in shell_mesh.LEVEL_KEYS:
            mesh = part[key]
            assert mesh.has_custom_normals
            corner = np.empty(len(mesh.loops) * 3, np.float32)
            mesh.corner_normals.foreach_get("vector", corner)
            point = np.empty(len(mesh.vertices) * 3, np.float32)
            mesh.attributes["satf_normal"].data.foreach_get("vector", point)
            loops = np.empty(len(mesh.loops), np.int32)
            mesh.loops.foreach_get("vertex_index", loops)
            np.testing.assert_allclose(corner.reshape(-1, 3), point.reshape(-1, 3)[loops], atol=1e-6)


def test_rebuild_replaces_the_generated_collection_as_a_whole():
    obj = curves_object(synthetic.scalp_groom(200, 10))
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    first = obj.satf.shells_collection
    meshes = len(bpy.data.meshes)
    count = len(first.objects)
    obj.satf.layers = 2
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert obj.satf.shells_collection == first and len(first.objects) == count
    assert len(bpy.data.meshes) == meshes  # the old meshes went with their objects
    assert {o["satf_layers"] for o in first.objects} == {2}
    assert sum(m.name.startswith("SATF Hair") for m in bpy.data.materials) == 1
    assert sum(c.name.startswith("SATF Shells") for c in bpy.data.collections) == 1


def test_a_rebuild_keeps_a_shell_mesh_the_artist_uses_elsewhere():
    """The old shells go in one batch, their meshes with them, but a mesh another object of
    the artist's shows (a level mesh linked to a prop) stays, with that object."""
    obj = curves_object(synthetic.scalp_groom(200, 10))
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    old = list(obj.satf.shells_collection.objects)
    kept = old[0]["satf_level_1"]
    prop = bpy.data.objects.new("Prop", kept)
    bpy.context.scene.collection.objects.link(prop)
    meshes, before = len(bpy.data.meshes), positions_of(kept)
    obj.satf.layers = 2
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert prop.data == kept and kept.name in bpy.data.meshes
    np.testing.assert_array_equal(positions_of(kept), before)  # not filled with the new shells
    assert old[0]["satf_level_1"] != kept and old[0]["satf_layers"] == 2  # the object got a new one
    assert len(bpy.data.meshes) == meshes + 1  # the others filled again, one made


def test_a_rebuild_of_shells_made_before_the_levels_leaves_no_mesh_behind():
    """Shells from before the level meshes keep their mesh as the object's data alone; a rebuild
    gives every object new meshes and removes the old ones (nothing else uses them)."""
    obj = curves_object(synthetic.scalp_groom(200, 10))
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    for o in shell_objects(obj):  # as such a file has them
        o.data = o["satf_level_0"]
        for key in ("satf_level_0", "satf_level_1", "satf_level_2"):
            del o[key]
    bpy.data.orphans_purge()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert all("satf_level_0" in o for o in shell_objects(obj))
    assert not [m.name for m in bpy.data.meshes if m.users == 0]


def positions_of(mesh) -> np.ndarray:
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    return co


@pytest.mark.parametrize("change", ["fewer clusters", "more clusters", "no levels"])
def test_a_rebuild_fills_the_old_shells_again_and_removes_what_it_no_longer_needs(change):
    """A rebuild fills the old objects and meshes again (removing IDs and making them anew is
    most of a large rebuild's time in Blender), removes the objects and level meshes it no
    longer needs, makes those it lacks, and its meshes are those a first build makes."""
    groom = synthetic.scalp_groom(300, 10, seed=2)
    obj = curves_object(groom)
    obj.satf.strands_per_cluster = 60 if change == "more clusters" else 20
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    first = shell_objects(obj)
    if change == "no levels":
        obj.satf.level_of_detail = False
    else:
        obj.satf.strands_per_cluster = 20 if change == "more clusters" else 60
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    made = sorted(shell_objects(obj), key=lambda o: o["satf_cluster"])
    levels = 1 if change == "no levels" else 3
    for o in made:
        assert [k in o for k in ("satf_level_0", "satf_level_1", "satf_level_2")] == [i < levels for i in range(3)]
    assert {m.name for m in bpy.data.meshes if m.name.startswith("SATF")} == {
        o[f"satf_level_{n}"].name for o in made for n in range(levels)
    }  # no mesh of the old shells left over
    kept = set(first) & set(made)
    assert len(kept) == min(len(first), len(made)) and len(bpy.data.objects) == len(made) + 4  # cube, lamp, camera
    # the same meshes as a first build of these settings makes
    fresh = curves_object(groom, name="Fresh")
    fresh.satf.strands_per_cluster, fresh.satf.level_of_detail = obj.satf.strands_per_cluster, levels == 3
    bpy.context.view_layer.objects.active = fresh
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    again = sorted(shell_objects(fresh), key=lambda o: o["satf_cluster"])
    assert len(again) == len(made)
    for a, b in zip(made, again, strict=True):
        for n in range(levels):
            ma, mb = a[f"satf_level_{n}"], b[f"satf_level_{n}"]
            np.testing.assert_array_equal(positions_of(ma), positions_of(mb))
            assert sorted(ma.attributes.keys()) == sorted(mb.attributes.keys())
            assert len(ma.materials) == len(mb.materials) == 1
            for attr, width in (("satf_normal", 3), ("satf_layer", 1), ("UVMap", 2)):
                np.testing.assert_array_equal(attribute(ma, attr, width), attribute(mb, attr, width))


def attribute(mesh, name: str, width: int) -> np.ndarray:
    data = mesh.attributes[name].data
    out = np.empty(len(data) * width, np.float32 if width > 1 else np.int32)
    data.foreach_get("vector" if width > 1 else "value", out)
    return out


def test_the_operator_can_be_undone():
    assert "UNDO" in bpy.types.SATF_OT_build_clusters.bl_options


@pytest.mark.parametrize(
    "setup, message",
    [
        ("none", "no active object"),
        ("mesh", "not a hair Curves object"),
        ("particles", "legacy particle hair: convert it to a Curves object"),
        ("empty", "no strands"),
        ("nan", "strand 3"),
    ],
)
def test_bad_sources_fail_with_a_clear_error_and_change_nothing(setup, message):
    if setup in ("mesh", "particles"):
        bpy.ops.mesh.primitive_uv_sphere_add()
        if setup == "particles":
            bpy.context.active_object.modifiers.new("hair", "PARTICLE_SYSTEM")
    elif setup == "none":
        bpy.context.view_layer.objects.active = None
    elif setup == "empty":
        data = bpy.data.hair_curves.new("Empty")
        obj = bpy.data.objects.new("Empty", data)
        bpy.context.scene.collection.objects.link(obj)
        bpy.context.view_layer.objects.active = obj
    else:
        g = synthetic.scalp_groom(20, 6)
        pts = g.points.copy()
        pts[3 * 6 + 2] = np.nan
        obj = curves_object(g)
        obj.data.position_data.foreach_set("vector", pts.ravel())
    collections = len(bpy.data.collections)
    objects = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.satf.build_clusters()
    assert len(bpy.data.collections) == collections and len(bpy.data.objects) == objects


def test_bad_strands_can_be_skipped_and_are_counted(capfd):
    g = synthetic.scalp_groom(40, 6)
    pts = g.points.copy()
    pts[[3 * 6 + 2, 7 * 6]] = np.nan
    obj = curves_object(g)
    obj.data.position_data.foreach_set("vector", pts.ravel())
    obj.satf.skip_bad = True
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    out, err = capfd.readouterr()
    assert "38 strands, 2 bad strands skipped" in out + err  # the operator's report
    assert len(shell_objects(obj)) >= 1


def test_object_settings_and_the_shells_link_survive_save_and_reload(tmp_path):
    obj = curves_object(synthetic.scalp_groom(100, 8))
    obj.satf.layers = 5
    obj.satf.core_radius = 0.4
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    path = tmp_path / "groom.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(app_template="")
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["Hair"]
    assert obj.satf.layers == 5 and abs(obj.satf.core_radius - 0.4) < 1e-6
    assert shell_objects(obj) and all(o.parent == obj for o in shell_objects(obj))
