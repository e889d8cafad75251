"""The main job (`make demo`): a real groom from ../shared/data through the whole
pipeline (curves → clusters → shells → HRIR-DB → maps → EEVEE), written to
out/demo.png beside the same scene rendered by EEVEE with its plain Curves
and by Cycles with the Principled Hair BSDF, with the times printed.

The four TressFX ponytail parts make one hairstyle; where ../shared/data is
absent a procedural scalp groom (hrir.synthetic) stands in.
"""

import time
from pathlib import Path

import bpy
import numpy as np
import OpenImageIO as oiio

from ...hrir import groom as hrir_groom
from ...hrir import synthetic
from ..adapters import curves, material, visibility
from ..live import session

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "tressfx"
PARTS = ("ponytail_back", "ponytail_front_top", "ponytail_side", "ponytail_tail")


def demo_groom(say=print) -> hrir_groom.Groom:
    files = [DATA / f"{name}.tfx" for name in PARTS]
    if all(f.exists() for f in files):
        parts = [hrir_groom.load(f) for f in files]
        say(f"groom: TressFX ponytail ({' + '.join(PARTS)}), {sum(p.strand_count for p in parts)} strands")
        offsets = [np.asarray(p.offsets[:-1]) + sum(len(q.points) for q in parts[:k]) for k, p in enumerate(parts)]
        points = np.concatenate([p.points for p in parts])
        return hrir_groom.from_arrays(points, np.concatenate([*offsets, [len(points)]]), source="TressFX ponytail")
    say(f"groom: {DATA} is absent; a procedural scalp groom stands in")
    return synthetic.scalp_groom(4000, 24)


def build_scene(g: hrir_groom.Groom, size: int):
    """An empty scene with the groom as a Curves object, a camera framing it and a sun."""
    from mathutils import Vector

    bpy.ops.wm.read_homefile(app_template="")
    sc = bpy.context.scene
    for o in list(sc.objects):
        if o.type in ("MESH", "LIGHT"):
            bpy.data.objects.remove(o)
    obj = curves.object_from_groom(bpy.context, g)
    lo, hi = g.bounds()
    extent = float(np.linalg.norm(hi - lo))
    radius = obj.data.attributes.new("radius", "FLOAT", "POINT")  # for the plain-curves renders
    radius.data.foreach_set("value", np.full(len(obj.data.points), 1.5e-3 * extent, np.float32))
    centre = Vector((lo + hi) / 2)
    cam = sc.camera
    cam.data.clip_end = 100 * extent
    cam.location = centre + Vector((0.9 * extent, -1.3 * extent, 0.25 * extent))
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sc.collection.objects.link(sun)
    sun.data.energy = 3.0
    sun.rotation_euler = (0.7, 0.3, 0.9)
    sc.world.color = (0.05, 0.05, 0.06)
    sc.render.resolution_x = sc.render.resolution_y = size
    sc.render.resolution_percentage = 100
    sc.render.image_settings.file_format = "PNG"
    bpy.context.view_layer.update()
    return sc, obj


def principled_hair_material(obj, melanin: float = 0.65, redness: float = 0.35) -> None:
    """The curves' own material, which all three renders show (the shells read it,
    operators/adapters/hair_material.py): a Principled Hair (Chiang) by melanin, brown
    by default (HAIR_SHADING §4.6's preset)."""
    hair = bpy.data.materials.new("Principled Hair")
    if bpy.app.version < (5, 0, 0):
        hair.use_nodes = True
    tree = hair.node_tree
    tree.nodes.clear()
    bsdf = tree.nodes.new("ShaderNodeBsdfHairPrincipled")
    bsdf.model = "CHIANG"
    bsdf.parametrization = "MELANIN"
    bsdf.inputs["Melanin"].default_value = melanin
    bsdf.inputs["Melanin Redness"].default_value = redness
    tree.links.new(bsdf.outputs[0], tree.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
    obj.data.materials.append(hair)


def _render(sc, engine: str, path: Path) -> float:
    sc.render.engine = engine
    sc.render.filepath = str(path)
    started = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - started


def run(out: Path = Path("out"), size: int = 256, say=print) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    g = demo_groom(say)
    sc, obj = build_scene(g, size)
    principled_hair_material(obj)
    started = time.perf_counter()
    if bpy.ops.satf.build_clusters() != {"FINISHED"}:
        raise RuntimeError("building the shells failed")
    state = session.state_of(obj)
    say(
        f"pipeline: {state.shells.clusters} clusters, {state.shells.layers} layers, {state.shells.hsv_count} HSVs, "
        f"DB and maps in {time.perf_counter() - started:.1f} s (maps {1e3 * state.seconds:.0f} ms)"
    )
    for d in state.plan.decisions:
        say(f"  planner: {d}")
    eevee = material.eevee_engine()
    sc.eevee.taa_render_samples = 4
    panels = {}
    # one frame each: on this software GL the first EEVEE frame includes compiling the shaders
    seconds = _render(sc, eevee, out / "demo-satf.png")
    panels["SATF shells, EEVEE"] = (out / "demo-satf.png", seconds)
    say(f"EEVEE, SATF shells, 4 samples: {seconds:.1f} s (first frame: shaders compiled in it)")
    visibility.render_plain_curves(obj, True)
    seconds = _render(sc, eevee, out / "demo-eevee-curves.png")
    panels["plain Curves, EEVEE"] = (out / "demo-eevee-curves.png", seconds)
    say(f"EEVEE, plain curves, 4 samples: {seconds:.1f} s (first frame)")
    sc.cycles.samples = 32
    sc.cycles.device = "CPU"
    seconds = _render(sc, "CYCLES", out / "demo-cycles.png")
    panels["Principled Hair, Cycles"] = (out / "demo-cycles.png", seconds)
    say(f"Cycles, Principled Hair BSDF, 32 samples: {seconds:.1f} s")
    row = [oiio.ImageBuf(str(path)) for path, _ in panels.values()]
    width = sum(b.spec().width for b in row)
    sheet = oiio.ImageBuf(oiio.ImageSpec(width, size, 3, oiio.UINT8))
    x = 0
    for b in row:
        oiio.ImageBufAlgo.paste(sheet, x, 0, 0, 0, b, roi=oiio.ROI(0, b.spec().width, 0, size, 0, 1, 0, 3))
        x += b.spec().width
    target = out / "demo.png"
    if not sheet.write(str(target)):
        raise RuntimeError(f"{target}: {sheet.geterror()}")
    say(f"wrote {target}: left to right " + ", ".join(f"{name} ({sec:.1f} s)" for name, (_, sec) in panels.items()))
    return target


def save_farm_blend(path: Path, frames: int = 8) -> Path:
    """The farm's scene (tests/test_farm.py, bench/bench_farm.py): the TressFX
    ponytail tail (a procedural groom where ../shared/data is absent), 64²,
    Cycles 1 sample, a camera moving round it over `frames` frames, its shells
    built, saved to `path`."""
    from mathutils import Vector

    tail = DATA / "ponytail_tail.tfx"
    g = hrir_groom.load(tail) if tail.exists() else synthetic.scalp_groom(300, 16, length=0.3)
    curves.object_from_groom(bpy.context, g)
    scene = bpy.context.scene
    lo, hi = g.bounds()
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    cam = scene.camera
    cam.data.clip_end = 100 * size
    for frame, side in ((1, -0.6), (frames, 0.6)):
        cam.location = Vector(centre + np.array([side * size, -1.6 * size, 0.2 * size]))
        cam.rotation_euler = (Vector(centre) - cam.location).to_track_quat("-Z", "Y").to_euler()
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.cycles.seed = 7
    scene.render.resolution_x = scene.render.resolution_y = 64
    scene.frame_start, scene.frame_end = 1, frames
    if bpy.ops.satf.build_clusters() != {"FINISHED"}:
        raise RuntimeError("the farm scene's shells could not be built")
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path
