"""bpy tier: every way an artist copies, appends, renames a hair object or deletes
and unlinks its shells by hand leaves each object with its own shells or none,
never touches another object's, and never leaves hair hidden in renders
without shells (issue 14, items 1 and 7)."""

import contextlib

import pytest

bpy = pytest.importorskip("bpy")

from hrir import synthetic  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def built(name="Hair", strands=120, seed=3):
    """A hair Curves object with shells, active and selected."""
    from satf_hair.operators.adapters.curves import object_from_groom

    obj = object_from_groom(bpy.context, synthetic.scalp_groom(strands, 8, seed=seed), name)
    bpy.context.view_layer.update()
    select(obj)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    return obj


def select(obj):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def shown(obj) -> bool:
    """Renders show the curves to the camera (no shells stand in for them)."""
    return not obj.hide_render and obj.visible_camera


def snapshot(obj):
    """What the artist would see of a groom: its shells, their parent, material and maps."""
    from satf_hair.operators.live import session

    coll = obj.satf.shells_collection
    key = obj.satf.groom_key
    return {
        "collection": coll.name if coll else None,
        "objects": sorted(o.name for o in coll.objects) if coll else [],
        "parents": {o.parent.name for o in coll.objects} if coll else set(),
        "material": session.material_name(key) in bpy.data.materials,
        "images": all(n in bpy.data.images for n in session.image_names(key)),
        "hidden": (obj.hide_render, obj.visible_camera, obj.visible_shadow),
    }


def duplicate(obj):
    """Shift+D on the hair object alone; the handlers run as after any operator."""
    select(obj)
    assert bpy.ops.object.duplicate() == {"FINISHED"}
    copy = bpy.context.active_object
    assert copy != obj
    bpy.context.view_layer.update()
    return copy


def test_a_duplicate_gets_no_shells_and_shows_its_curves():
    hair = built()
    before = snapshot(hair)
    copy = duplicate(hair)
    assert copy.satf.shells_collection is None and copy.satf.groom_key == ""
    assert shown(copy)  # it had been copied hidden, with no shells of its own
    assert snapshot(hair) == before


def test_building_and_removing_on_a_duplicate_leave_the_original_alone():
    hair = built()
    before = snapshot(hair)
    copy = duplicate(hair)
    select(copy)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert snapshot(hair) == before  # not reparented, not replaced
    assert copy.satf.shells_collection != hair.satf.shells_collection
    assert copy.satf.groom_key and copy.satf.groom_key != hair.satf.groom_key
    assert {o.parent for o in copy.satf.shells_collection.objects} == {copy}
    assert bpy.ops.satf.remove_shells() == {"FINISHED"}
    assert snapshot(hair) == before and shown(copy)


@contextlib.contextmanager
def handlers_off():
    """A change the handlers have not seen yet (a script between two updates)."""
    from satf_hair.operators.live import handlers

    handlers.unregister_handlers()
    try:
        yield
    finally:
        handlers.register_handlers()


def test_a_copy_the_handlers_have_not_seen_is_still_not_the_owner():
    """The operators check ownership themselves."""
    hair = built()
    before = snapshot(hair)
    with handlers_off():
        copy = hair.copy()
        bpy.context.scene.collection.objects.link(copy)
        select(copy)
        assert bpy.ops.satf.remove_shells() == {"FINISHED"}  # says it is a copy; removes nothing of the original's
        assert snapshot(hair) == before and copy.satf.shells_collection is None and shown(copy)
        copy2 = hair.copy()
        bpy.context.scene.collection.objects.link(copy2)
        select(copy2)
        assert bpy.ops.satf.build_clusters() == {"FINISHED"}
        assert snapshot(hair) == before and copy2.satf.groom_key != hair.satf.groom_key


def test_duplicating_with_the_shells_selected_deletes_only_the_copies():
    hair = built()
    before = snapshot(hair)
    select(hair)
    for o in hair.satf.shells_collection.objects:
        o.select_set(True)
    assert bpy.ops.object.duplicate() == {"FINISHED"}
    bpy.context.view_layer.update()
    assert snapshot(hair) == before  # the copied shells (parented to the copy) are gone, the original's stay
    copies = [o for o in bpy.data.objects if o.type == "CURVES" and o != hair]
    assert len(copies) == 1 and not copies[0].children and shown(copies[0])


def test_renaming_keeps_the_shells_and_a_rebuild_replaces_them():
    hair = built()
    hair.name = "Renamed Hair"
    bpy.context.view_layer.update()
    coll = hair.satf.shells_collection
    assert coll is not None and coll.satf_owner == hair
    select(hair)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert hair.satf.shells_collection == coll
    assert sum(c.name.startswith("SATF Shells") for c in bpy.data.collections) == 1


def test_deleting_the_shells_collection_by_hand_cleans_up_and_shows_the_curves():
    from satf_hair.operators.live import session

    hair = built()
    key = hair.satf.groom_key
    shells = [o.name for o in hair.satf.shells_collection.objects]
    bpy.data.collections.remove(hair.satf.shells_collection)
    bpy.context.view_layer.update()
    assert not any(name in bpy.data.objects for name in shells)  # no orphan shell objects
    assert session.material_name(key) not in bpy.data.materials  # no leaked material
    assert not any(n in bpy.data.images for n in session.image_names(key))
    assert shown(hair) and hair.satf.groom_key == ""
    select(hair)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert hair.satf.shells_collection is not None


def test_remove_shells_after_the_collection_was_deleted_before_any_handler():
    """The collection deleted and Remove Shells pressed at once: the shells moved out of
    the collection are found by their parent and removed, the curves shown."""
    hair = built()
    with handlers_off():
        shells = list(hair.satf.shells_collection.objects)
        for o in shells:
            bpy.context.scene.collection.objects.link(o)  # Outliner ▸ Delete keeps the children
        bpy.data.collections.remove(hair.satf.shells_collection)
        select(hair)
        assert bpy.ops.satf.remove_shells() == {"FINISHED"}
        assert not [o for o in bpy.data.objects if "satf_cluster" in o]
        assert shown(hair)


def test_a_rebuild_links_an_unlinked_shells_collection_again():
    hair = built()
    coll = hair.satf.shells_collection
    bpy.context.scene.collection.children.unlink(coll)
    select(hair)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    assert coll in bpy.context.scene.collection.children_recursive[:]
    assert all(o.visible_get() for o in coll.objects)


def test_removing_shells_keeps_what_the_artist_put_in_their_collection():
    hair = built()
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    for c in list(cube.users_collection):
        c.objects.unlink(cube)
    hair.satf.shells_collection.objects.link(cube)
    select(hair)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}  # a rebuild keeps it
    assert cube.name in hair.satf.shells_collection.objects
    assert bpy.ops.satf.remove_shells() == {"FINISHED"}
    assert cube.name in bpy.data.objects and cube.name in bpy.context.scene.collection.objects


def test_appending_a_groom_twice_gives_each_its_own_key_material_and_maps(tmp_path):
    from satf_hair.operators.live import session

    built()
    path = tmp_path / "groom.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(app_template="")
    for _ in range(2):
        assert bpy.ops.wm.append(directory=f"{path}/Object/", filename="Hair") == {"FINISHED"}
    bpy.context.view_layer.update()
    grooms = [o for o in bpy.data.objects if o.type == "CURVES"]
    assert len(grooms) == 2
    keys = {o.satf.groom_key for o in grooms}
    assert len(keys) == 2 and "" not in keys
    for obj in grooms:
        coll = obj.satf.shells_collection
        assert coll is not None and coll.satf_owner == obj and {o.parent for o in coll.objects} == {obj}
        mat = coll.objects[0].data.materials[0]
        assert mat.name == session.material_name(obj.satf.groom_key)
        images = [n.image.name for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
        fibre = session.fibre_image_name(obj.satf.groom_key)  # the groom's own fibre slice, several taps of it
        maps = sorted({name for name in images if name != fibre})  # four bilinear taps of each map image
        assert fibre in images and maps == sorted(session.image_names(obj.satf.groom_key)[2 - len(maps) :])
        attrs = {n.attribute_name for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeAttribute"}
        assert any(obj.satf.groom_key in a for a in attrs)


def test_maps_are_still_written_after_a_save_copy(tmp_path):
    """File ▸ Save Copy left the maps as unpacked file images without pixels: the next
    refresh failed to write them (found by tests/test_blend_fuzz.py)."""
    from satf_hair.operators.live import online, session

    hair = built()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "copy.blend"), copy=True)
    assert online.refresh(bpy.context.scene, hair, force=True)
    img = bpy.data.images[session.image_names(hair.satf.groom_key)[1]]
    import numpy as np

    px = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(px)
    assert img.has_data and px[0::4].max() > 0.0


def test_a_linked_groom_is_read_only_and_nothing_in_its_library_changes(tmp_path):
    """Linked from a library: left as it is (no repair can write it), refreshed without
    error, the library file never written."""
    import hashlib

    from satf_hair.operators.live import session

    built()
    path = tmp_path / "library.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    bpy.ops.wm.read_homefile(app_template="")
    assert bpy.ops.wm.link(directory=f"{path}/Object/", filename="Hair") == {"FINISHED"}
    bpy.context.view_layer.update()
    linked = bpy.data.objects["Hair"]
    assert linked.library is not None and linked.satf.shells_collection is not None
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    bpy.context.scene.frame_set(2)  # the frame handler refreshes what it can
    assert session.problem_of(linked) is None
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
