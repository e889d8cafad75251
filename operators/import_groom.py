"""File ▸ Import ▸ Hair (.hair, .tfx): groom files as hair Curves objects, for artists who
would otherwise need Python to reach `hrir.groom.load`; drag and drop onto the 3D viewport too.

All or nothing: every selected file is read before anything is made, so one bad file
cancels the import with its name and problem in the report, and no object, curves data
or anything else is left behind (nothing the user made is changed).
"""

import dataclasses
import os
from pathlib import Path

import bpy
import numpy as np
from bpy_extras.io_utils import ImportHelper, axis_conversion, orientation_helper

from ..hrir import groom as hrir_groom
from .adapters import curves

# The axes each format stores its points in, as Forward/Up pairs: TressFX is Y up (the reader
# already turns it Z up, hrir/groom.py read_tfx), Cem Yuksel's HAIR format is Z up.
FORMAT_AXES = {".tfx": ("-Z", "Y"), ".hair": ("Y", "Z")}


def selected_paths(directory: str, files, filepath: str) -> list[Path]:
    """The files the browser (or a drop) handed over: `files` in `directory`, else
    the one `filepath` a script gives."""
    names = [f.name for f in files if f.name]
    if names:
        folder = directory or os.path.dirname(filepath)
        return [Path(folder, name) for name in names]
    return [Path(filepath)] if filepath else []


def read_grooms(paths, *, skip_bad: bool) -> tuple[list, list[str]]:
    """Every file's Groom, and the problems of those that cannot be read (file named)."""
    grooms, problems = [], []
    for path in paths:
        try:
            grooms.append(hrir_groom.load(path, skip_bad=skip_bad))
        except (hrir_groom.GroomError, OSError) as exc:
            message = str(exc)
            problems.append(message if str(path) in message else f"{path}: {message}")
    return grooms, problems


def file_matrix(suffix: str, forward: str | None, up: str | None, scale: float) -> np.ndarray:
    """3 x 3 from the reader's Z-up points to Blender's: the reader's own turn undone,
    then the file's stated `forward`/`up` turned into Blender's axes (None: the format's own), scaled."""
    own = FORMAT_AXES[suffix.lower()]
    undo = np.array(axis_conversion(from_forward=own[0], from_up=own[1]), np.float64).T
    turn = np.array(axis_conversion(from_forward=forward or own[0], from_up=up or own[1]), np.float64)
    return scale * (turn @ undo)


def placed(groom: hrir_groom.Groom, suffix: str, forward, up, scale: float) -> hrir_groom.Groom:
    """`groom` turned and scaled by `file_matrix`, its radii scaled with it and given
    the render engines' default radius where the file has none."""
    matrix = file_matrix(suffix, forward, up, scale)
    radii = groom.radii if groom.radii is not None else np.full(len(groom.points), curves.DEFAULT_RADIUS)
    points = (groom.points.astype(np.float64) @ matrix.T).astype(np.float32)
    return dataclasses.replace(groom, points=points, radii=(radii * scale).astype(np.float32))


def joined(grooms: list) -> hrir_groom.Groom:
    """The parts of one groom (each with radii, see `placed`) as one Groom."""
    starts = np.cumsum([0] + [len(g.points) for g in grooms[:-1]])
    offsets = np.concatenate([[0]] + [g.offsets[1:] + s for g, s in zip(grooms, starts, strict=True)])
    return hrir_groom.Groom(
        points=np.concatenate([g.points for g in grooms]),
        offsets=offsets.astype(np.int64),
        radii=np.concatenate([g.radii for g in grooms]),
        source=", ".join(g.source for g in grooms),
        skipped=sum(g.skipped for g in grooms),
    )


def joined_name(paths) -> str:
    """The parts' common name ('ponytail' for ponytail_side.tfx, ponytail_back.tfx, ...)."""
    if len(paths) == 1:
        return paths[0].stem
    stems = [p.stem for p in paths]
    size = 0
    while all(len(s) > size and s[size] == stems[0][size] for s in stems):
        size += 1
    return stems[0][:size].rstrip(" _-.") or "Hair"


def curves_object(context, groom: hrir_groom.Groom, name: str):
    """A Curves object of `groom` (curves.object_from_groom) with its radii as the `radius` point attribute."""
    obj = curves.object_from_groom(context, groom, name)
    obj.data.attributes.new("radius", "FLOAT", "POINT").data.foreach_set("value", groom.radii)
    return obj


def summary(objects, grooms, paths) -> str:
    """What the import made and what it left out, for the status bar."""
    strands = sum(g.strand_count for g in grooms)
    points = sum(len(g.points) for g in grooms)
    made = f"'{objects[0].name}'" if len(objects) == 1 else f"{len(objects)} objects"
    text = f"Imported {len(paths)} file(s) as {made}: {strands:,} strands, {points:,} points"
    skipped = [f"{g.skipped} in {Path(p).name}" for g, p in zip(grooms, paths, strict=True) if g.skipped]
    if skipped:
        text += f"; bad strands skipped: {', '.join(skipped)}"
    plain = [Path(p).name for g, p in zip(grooms, paths, strict=True) if g.radii is None]
    if plain:
        text += f"; default radius {curves.DEFAULT_RADIUS} for {', '.join(plain)} (no thickness in the file)"
    return text


def select_only(context, objects) -> None:
    """The new objects selected and the last one active, as other importers leave them."""
    for obj in context.selected_objects:
        obj.select_set(False)
    for obj in objects:
        obj.select_set(True)
    context.view_layer.objects.active = objects[-1]


# Forward/Up are the file's own axes, used with Format's Axes off; their defaults the Y-up
# convention (glTF, FBX, many exported .hair files), the case an artist turns that off for
@orientation_helper(axis_forward="-Z", axis_up="Y")
class SATF_OT_import_groom(bpy.types.Operator, ImportHelper):
    """Import hair grooms (Cem Yuksel's .hair, TressFX .tfx) as hair Curves objects"""

    bl_idname = "satf.import_groom"
    bl_label = "Import Hair"
    bl_options = {"REGISTER", "UNDO", "PRESET"}

    filter_glob: bpy.props.StringProperty(default="*.hair;*.tfx", options={"HIDDEN"})
    directory: bpy.props.StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE", "SKIP_PRESET"})
    files: bpy.props.CollectionProperty(
        type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE", "SKIP_PRESET"}
    )
    join: bpy.props.BoolProperty(
        name="One Object",
        description="Import all the files as one Curves object (the parts of one groom) instead of one object each",
        default=False,
    )
    scale: bpy.props.FloatProperty(
        name="Scale", description="Scale the strands and their radii by this", default=1.0, min=1e-6, soft_max=100.0
    )
    use_format_axes: bpy.props.BoolProperty(
        name="Format's Axes",
        description="Take each format's own axes (TressFX Y up, HAIR Z up); off: the file's Forward and Up below",
        default=True,
    )
    skip_bad: bpy.props.BoolProperty(
        name="Skip Bad Strands",
        description="Leave out strands that cannot be used (NaN, too few points, no length) and say how many; "
        "off: such a strand cancels the import",
        default=True,
    )

    def invoke(self, context, event):
        return self.invoke_popup(context)  # a drop has its files: the options only; else the browser

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        for name in ("join", "scale", "skip_bad", "use_format_axes"):
            layout.prop(self, name)
        axes = layout.column()
        axes.enabled = not self.use_format_axes
        axes.prop(self, "axis_forward")
        axes.prop(self, "axis_up")

    def execute(self, context):
        paths = selected_paths(self.directory, self.files, self.filepath)
        if not paths:
            self.report({"ERROR"}, "No hair file chosen")
            return {"CANCELLED"}
        grooms, problems = read_grooms(paths, skip_bad=self.skip_bad)
        if problems:
            self.report({"ERROR"}, "Nothing imported: " + "; ".join(problems))
            return {"CANCELLED"}
        axes = (None, None) if self.use_format_axes else (self.axis_forward, self.axis_up)
        parts = [placed(g, p.suffix, *axes, self.scale) for g, p in zip(grooms, paths, strict=True)]
        if context.object is not None and context.object.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        if self.join:
            objects = [curves_object(context, joined(parts), joined_name(paths))]
        else:
            objects = [curves_object(context, g, p.stem) for g, p in zip(parts, paths, strict=True)]
        select_only(context, objects)
        self.report({"INFO"}, summary(objects, grooms, paths))
        return {"FINISHED"}


class SATF_FH_import_groom(bpy.types.FileHandler):
    """Drop .hair/.tfx files onto the 3D viewport to import them"""

    bl_idname = "SATF_FH_import_groom"
    bl_label = "Hair (.hair, .tfx)"
    bl_import_operator = SATF_OT_import_groom.bl_idname
    bl_file_extensions = ".hair;.tfx"

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == "VIEW_3D"


def menu_entry(self, context):
    self.layout.operator(SATF_OT_import_groom.bl_idname, text="Hair (.hair, .tfx)")


def register_menu():
    bpy.types.TOPBAR_MT_file_import.append(menu_entry)


def unregister_menu():
    bpy.types.TOPBAR_MT_file_import.remove(menu_entry)


CLASSES = (SATF_OT_import_groom, SATF_FH_import_groom)
