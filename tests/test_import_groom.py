"""Second tier: File ▸ Import ▸ Hair (.hair, .tfx), the operator satf.import_groom, its
drag-and-drop FileHandler and its menu entry, on the real TressFX grooms of
../shared/data and on .hair and broken files made here."""

import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from hrir import groom as hrir_groom  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]
TRESSFX = Path(__file__).resolve().parents[2] / "shared" / "data" / "tressfx"
MOHAWK = TRESSFX / "ratboy_mohawk.tfx"  # TressFX 4
PONYTAIL = [TRESSFX / f"ponytail_{part}.tfx" for part in ("side", "front_top", "back", "tail")]  # TressFX 3
needs_data = pytest.mark.skipif(not MOHAWK.is_file(), reason="../shared/data is absent")
DEFAULT_RADIUS = 0.005  # operators/adapters/curves.py: the radius the render engines draw curves at


def write_hair(path, strands, thickness=None):
    """A Cem Yuksel .hair file of `strands` (lists of points), with a thickness array if given."""
    points = np.concatenate(strands).astype("<f4")
    bits = 1 | 2 | (4 if thickness is not None else 0)
    head = struct.pack("<4sIIIIff3f88s", b"HAIR", len(strands), len(points), bits, 0, 0.0, 1.0, 0, 0, 0, b"")
    segments = np.array([len(s) - 1 for s in strands], "<u2")
    extra = b"" if thickness is None else np.asarray(thickness, "<f4").tobytes()
    path.write_bytes(head + segments.tobytes() + points.tobytes() + extra)
    return path


def some_strands(count=5, points=6, seed=0):
    rng = np.random.default_rng(seed)
    roots = rng.normal(size=(count, 1, 3))
    steps = np.linspace(0, 1, points)[None, :, None] * rng.normal(size=(count, 1, 3))
    return list(roots + steps + [0, 0, 2])


def curves_of(obj):
    """(points N x 3, offsets, radius attribute or None) of a Curves object."""
    data = obj.data
    points = np.empty(len(data.points) * 3, np.float32)
    data.position_data.foreach_get("vector", points)
    offsets = np.empty(len(data.curves) + 1, np.int32)
    data.curve_offset_data.foreach_get("value", offsets)
    attr = data.attributes.get("radius")
    radii = None
    if attr is not None:
        assert (attr.domain, attr.data_type) == ("POINT", "FLOAT")
        radii = np.empty(len(data.points), np.float32)
        attr.data.foreach_get("value", radii)
    return points.reshape(-1, 3), offsets, radii


def new_objects(before):
    return [o for o in bpy.data.objects if o.name not in before]


def data_counts():
    """How much of everything the file holds: a cancelled import changes none of it."""
    return {name: len(getattr(bpy.data, name)) for name in ("objects", "hair_curves", "meshes", "collections")}


def test_the_operator_menu_entry_and_file_handler_are_registered(addon):
    handler = bpy.types.SATF_FH_import_groom
    assert handler.bl_file_extensions == ".hair;.tfx"
    assert handler.bl_import_operator == "satf.import_groom"
    assert handler.poll_drop(SimpleNamespace(area=SimpleNamespace(type="VIEW_3D")))
    assert not handler.poll_drop(SimpleNamespace(area=SimpleNamespace(type="IMAGE_EDITOR")))
    assert not handler.poll_drop(SimpleNamespace(area=None))
    op = bpy.ops.satf.import_groom.get_rna_type()
    assert op.properties["filter_glob"].default == "*.hair;*.tfx"
    assert {"files", "directory", "filepath", "axis_forward", "axis_up", "scale", "join"} <= set(op.properties.keys())
    module = __import__("satf_hair.operators.import_groom", fromlist=["menu_entry"])
    assert module.menu_entry in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
    assert {"REGISTER", "UNDO", "PRESET"} <= module.SATF_OT_import_groom.bl_options


def test_unregister_removes_the_operator_handler_and_menu_entry(addon):
    module = __import__("satf_hair.operators.import_groom", fromlist=["menu_entry"])
    addon.unregister()
    try:
        assert not hasattr(bpy.types, "SATF_FH_import_groom")
        assert not hasattr(bpy.types, "SATF_OT_import_groom")
        assert module.menu_entry not in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
    finally:
        addon.register()
    assert hasattr(bpy.types, "SATF_FH_import_groom")


@needs_data
def test_a_tfx_file_becomes_a_selected_active_curves_object_equal_to_the_reader(addon, capfd):
    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(filepath=str(MOHAWK)) == {"FINISHED"}
    (obj,) = new_objects(before)
    g = hrir_groom.load(MOHAWK, skip_bad=True)
    points, offsets, radii = curves_of(obj)
    assert obj.type == "CURVES" and obj.name == "ratboy_mohawk"
    assert len(offsets) - 1 == g.strand_count and len(points) == len(g.points)
    np.testing.assert_array_equal(offsets, g.offsets)
    np.testing.assert_allclose(points, g.points, atol=1e-6)  # the reader's Z up, scale 1
    np.testing.assert_array_equal(radii, np.full(len(points), DEFAULT_RADIUS, np.float32))  # TressFX has none
    assert list(bpy.context.selected_objects) == [obj] and bpy.context.view_layer.objects.active == obj
    out, err = capfd.readouterr()
    assert f"'ratboy_mohawk': {g.strand_count:,} strands, {len(g.points):,} points" in out + err
    assert f"default radius {DEFAULT_RADIUS} for ratboy_mohawk.tfx" in out + err


@needs_data
def test_several_files_become_one_object_each_or_one_object_joined(addon, capfd):
    grooms = [hrir_groom.load(p, skip_bad=True) for p in PONYTAIL]
    files = [{"name": p.name} for p in PONYTAIL]
    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(directory=str(TRESSFX), files=files) == {"FINISHED"}
    made = new_objects(before)
    assert sorted(o.name for o in made) == sorted(p.stem for p in PONYTAIL)
    for path, g in zip(PONYTAIL, grooms, strict=True):
        points, offsets, _ = curves_of(bpy.data.objects[path.stem])
        assert len(offsets) - 1 == g.strand_count and len(points) == len(g.points)
        np.testing.assert_allclose(points, g.points, atol=1e-6)
    assert set(bpy.context.selected_objects) == set(made)

    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(directory=str(TRESSFX), files=files, join=True) == {"FINISHED"}
    (obj,) = new_objects(before)
    points, offsets, radii = curves_of(obj)
    assert obj.name == "ponytail" and list(bpy.context.selected_objects) == [obj]
    assert len(offsets) - 1 == sum(g.strand_count for g in grooms) == 3066 + 876 + 517 + 255
    np.testing.assert_allclose(points, np.concatenate([g.points for g in grooms]), atol=1e-6)
    assert len(radii) == len(points)
    strands = sum(g.strand_count for g in grooms)
    assert f"Imported 4 file(s) as 'ponytail': {strands:,} strands" in "".join(capfd.readouterr())


def test_a_hair_file_gives_its_thickness_as_radius_and_scale_scales_both(addon, tmp_path):
    strands = some_strands()
    thickness = np.linspace(0.01, 0.03, sum(len(s) for s in strands))
    path = write_hair(tmp_path / "curls.hair", strands, thickness)
    g = hrir_groom.load(path)
    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(filepath=str(path)) == {"FINISHED"}
    (obj,) = new_objects(before)
    points, _, radii = curves_of(obj)
    np.testing.assert_allclose(points, g.points, atol=1e-6)  # HAIR is Z up: unturned
    np.testing.assert_allclose(radii, g.radii, rtol=1e-6)
    np.testing.assert_allclose(radii, thickness / 2, rtol=1e-6)  # a thickness is a diameter

    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(filepath=str(path), scale=2.5) == {"FINISHED"}
    (obj,) = new_objects(before)
    points, _, radii = curves_of(obj)
    np.testing.assert_allclose(points, 2.5 * g.points, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(radii, 2.5 * g.radii, rtol=1e-6)


def test_the_files_axes_turn_the_points_into_blenders_z_up(addon, tmp_path):
    strands = some_strands(seed=1)
    path = write_hair(tmp_path / "yup.hair", strands)
    x, y, z = strands[0][-1]
    before = set(bpy.data.objects.keys())
    args = {"filepath": str(path), "use_format_axes": False, "axis_forward": "-Z", "axis_up": "Y"}
    assert bpy.ops.satf.import_groom(**args) == {"FINISHED"}
    points, offsets, radii = curves_of(new_objects(before)[0])
    np.testing.assert_allclose(points[offsets[1] - 1], [x, -z, y], atol=1e-6)  # the file's Y is Blender's Z
    np.testing.assert_array_equal(radii, np.full(len(points), DEFAULT_RADIUS, np.float32))  # no thickness array

    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(**args | {"axis_up": "X"}) == {"FINISHED"}  # forward -Z, up X
    points, offsets, _ = curves_of(new_objects(before)[0])
    assert points[offsets[1] - 1] == pytest.approx([-y, -z, x], abs=1e-6)


@needs_data
def test_a_tfx_file_with_its_axes_stated_as_blenders_keeps_its_stored_coordinates(addon):
    path = PONYTAIL[-1]
    head = path.read_bytes()[:296]
    strands, per = struct.unpack_from("<II", head, 4)
    offset = struct.unpack_from("<I", head, 144)[0] or 296
    stored = np.fromfile(path, "<f4", count=strands * per * 3, offset=offset).reshape(-1, 3)
    before = set(bpy.data.objects.keys())
    args = {"filepath": str(path), "use_format_axes": False, "axis_forward": "Y", "axis_up": "Z"}
    assert bpy.ops.satf.import_groom(**args) == {"FINISHED"}
    points, _, _ = curves_of(new_objects(before)[0])
    np.testing.assert_allclose(points, stored, atol=1e-6)  # the reader's Y-up turn undone, no other
    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(**args | {"axis_forward": "-Z", "axis_up": "Y"}) == {"FINISHED"}
    points, _, _ = curves_of(new_objects(before)[0])
    np.testing.assert_allclose(points, hrir_groom.load(path).points, atol=1e-6)  # the format's own axes


def broken_files(tmp_path):
    """(path, what the report says) for files no reader accepts."""
    rng = np.random.default_rng(7)
    hair = write_hair(tmp_path / "whole.hair", some_strands()).read_bytes()
    cases = {
        "truncated.hair": (hair[: len(hair) - 9], "truncated"),
        "noise.hair": (rng.bytes(4096), "not a HAIR file"),
        "empty.hair": (b"", "shorter than the 128-byte HAIR header"),
        "noise.tfx": (b"\x00\x00\x80\x7f" + rng.bytes(4092), "is not 3.x or 4.x"),  # version NaN
        "empty.tfx": (b"", "too short for a TressFX header"),
    }
    if MOHAWK.is_file():
        tfx = MOHAWK.read_bytes()
        cases["truncated.tfx"] = (tfx[: len(tfx) // 2], "truncated or corrupt")
    for name, (data, _) in cases.items():
        (tmp_path / name).write_bytes(data)
    return [(tmp_path / name, why) for name, (_, why) in cases.items()]


def test_a_bad_file_cancels_naming_the_file_and_makes_nothing(addon, tmp_path):
    for path, why in broken_files(tmp_path):
        counts, active = data_counts(), bpy.context.view_layer.objects.active
        with pytest.raises(RuntimeError, match="Nothing imported") as caught:
            bpy.ops.satf.import_groom(filepath=str(path))
        assert str(path) in str(caught.value) and why in str(caught.value), (path.name, str(caught.value))
        assert data_counts() == counts and bpy.context.view_layer.objects.active == active


def test_one_bad_file_among_good_ones_imports_none_of_them(addon, tmp_path):
    write_hair(tmp_path / "good.hair", some_strands())
    write_hair(tmp_path / "also_good.hair", some_strands(seed=2))
    (tmp_path / "bad.tfx").write_bytes(b"")
    counts = data_counts()
    selected = list(bpy.context.selected_objects)
    files = [{"name": n} for n in ("good.hair", "bad.tfx", "also_good.hair")]
    for join in (False, True):
        with pytest.raises(RuntimeError, match=r"bad\.tfx") as caught:
            bpy.ops.satf.import_groom(directory=str(tmp_path), files=files, join=join)
        assert "good.hair" not in str(caught.value)
        assert data_counts() == counts and list(bpy.context.selected_objects) == selected


def test_bad_strands_are_skipped_and_reported_or_cancel(addon, tmp_path, capfd):
    strands = some_strands(count=6)
    strands[2] = strands[2].copy()
    strands[2][3] = np.nan
    path = write_hair(tmp_path / "frayed.hair", strands)
    before = set(bpy.data.objects.keys())
    assert bpy.ops.satf.import_groom(filepath=str(path)) == {"FINISHED"}
    _, offsets, _ = curves_of(new_objects(before)[0])
    assert len(offsets) - 1 == 5 == hrir_groom.load(path, skip_bad=True).strand_count
    assert "5 strands, 30 points; bad strands skipped: 1 in frayed.hair" in "".join(capfd.readouterr())

    counts = data_counts()
    with pytest.raises(RuntimeError, match="strand 2 has NaN or Inf coordinates"):
        bpy.ops.satf.import_groom(filepath=str(path), skip_bad=False)
    assert data_counts() == counts


def test_a_missing_file_or_none_chosen_is_an_error(addon, tmp_path):
    counts = data_counts()
    with pytest.raises(RuntimeError, match="no such groom file"):
        bpy.ops.satf.import_groom(filepath=str(tmp_path / "gone.hair"))
    with pytest.raises(RuntimeError, match="No hair file chosen"):
        bpy.ops.satf.import_groom()
    assert data_counts() == counts
