"""online: one on-line update (look-ups, maps, shadows) at the paper's human hair
scale (NOTES §8: about 40 clusters, 21 K strands, 42 K HSVs), and the time the
effects planner saves, measured side by side in this run."""

import dataclasses
import itertools
import statistics
import time
import tracemalloc

import common
import numpy as np

from hrir import cluster, effects, global_shadow, satf, shells, synthetic
from hrir import db as hrir_db
from hrir import world as hrir_world
from hrir.scene import Camera, Light

RUNS = 15
LOD_VIEWS = {"1080p": (1920, 1080), "512": (512, 512), "256": (256, 256)}  # the camera's size on screen
FRAMES = 24
PAPER_SECTIONS = 32  # 40 clusters x 4 layers x 31 x 8: ~40 K HSVs, the paper's scale (the default too)


def median_ms(fn, runs=RUNS) -> float:
    return 1e3 * statistics.median(common.seconds(fn) for _ in range(runs))


def blender_frames(size: int = 256) -> dict:
    """The same groom in Blender: the time to upload one update's maps into the
    images, and a warm EEVEE frame of the shells beside one of the plain Curves."""
    import bpy

    with common.registered_addon() as addon:
        return _blender_frames(bpy, addon, size)


def _blender_frames(bpy, addon, size):
    import importlib
    import tempfile

    online = addon.operators.live.online
    bpy.ops.wm.read_homefile(app_template="")
    sc = bpy.context.scene
    for o in list(sc.objects):
        if o.type == "MESH":
            bpy.data.objects.remove(o)
    g = synthetic.scalp_groom(21000, 32)
    obj = importlib.import_module("satf_hair.operators.adapters.curves").object_from_groom(bpy.context, g)
    sc.camera.location = (0.0, -0.9, 0.05)
    sc.camera.rotation_euler = (1.57, 0.0, 0.0)
    obj.satf.strands_per_cluster = 525  # 40 clusters
    obj.satf.sections = PAPER_SECTIONS
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    st = addon.operators.live.session.state_of(obj)
    look = st.plan.appearance
    maps = st.builder.update(online.scene_read.camera_of(sc), st.plan.lights, kappa=look.kappa, shadow=st.plan.shadow)
    upload = median_ms(lambda: addon.operators.live.map_images.write(obj.satf.groom_key, maps), runs=5)
    sc.render.engine = addon.operators.adapters.material.eevee_engine()
    sc.render.resolution_x = sc.render.resolution_y = size
    sc.eevee.taa_render_samples = 1
    sc.render.filepath = tempfile.mktemp(suffix=".png")

    def frame():
        return 1e3 * common.seconds(lambda: bpy.ops.render.render(write_still=False))

    frame()  # compiles the shells' shaders
    shells_ms = min(frame() for _ in range(2))
    addon.operators.adapters.visibility.render_plain_curves(obj, True)
    frame()
    curves_ms = min(frame() for _ in range(2))
    return {
        "blender_upload_ms": upload,
        "eevee_frame_ms_shells": shells_ms,
        "eevee_frame_ms_plain_curves": curves_ms,
        "blender_render_size": size,
        "blender_hsvs": st.shells.hsv_count,
        "blender_atlas": list(maps.alpha.shape),
    }


def _production_update(camera, key, db) -> dict:
    sh = shells.build(cluster.build(synthetic.scalp_groom(20000, 32)), db_params=db.params)
    fast, oracle = satf.MapBuilder(sh, db), satf.MapBuilder(sh, db, backend="numpy")
    images = satf.Images.new(fast.height, fast.width)
    maps = fast.update(camera, [key], into=images)  # warm: the buffers faulted in once
    shadow = {"through": fast.global_shadow, "through_lights": frozenset({0})}  # the planner's for a casting sun
    fast.update(camera, [key], into=images, **shadow)
    views = {size: dataclasses.replace(camera, width=w, height=h) for size, (w, h) in LOD_VIEWS.items()}
    # a light dragged by the artist: a new direction every update, so no azimuths of it are kept
    turns = (np.array([0.0, d, 0.0]) for d in (0.02, -0.02))
    dragged = itertools.cycle([dataclasses.replace(key, direction=key.direction + t) for t in turns])
    t = common.interleaved(
        RUNS,
        native=lambda: fast.update(camera, [key], into=images),
        native_light_moved=lambda: fast.update(camera, [next(dragged)], into=images),
        native_new_arrays=lambda: fast.update(camera, [key]),
        global_shadow_new_light=lambda: (
            fast.global_shadow.forget(),
            fast.update(camera, [key], into=images, **shadow),
        ),
        global_shadow_kept=lambda: fast.update(camera, [key], into=images, **shadow),
        numpy=lambda: oracle.update(camera, [key]),
        **{
            f"lod_{size}": (lambda v=v: fast.update(v, [key], into=images, lod=True, cull=True))
            for size, v in views.items()
        },
    )
    levels = {size: list(fast.update(v, [key], into=images, lod=True).levels) for size, v in views.items()}
    out = {
        "production_update_ms": 1e3 * t["native"],
        "production_update_ms_new_arrays": 1e3 * t["native_new_arrays"],
        # the light moved since the last update: its azimuths made in the update (a standing one's are kept)
        "production_update_ms_light_moved": 1e3 * t["native_light_moved"],
        # with the global shadow the planner adds for a casting sun: a new light's, and a new view's (kept)
        "production_update_ms_global_shadow_new_light": 1e3 * t["global_shadow_new_light"],
        "production_update_ms_global_shadow_kept": 1e3 * t["global_shadow_kept"],
        "production_numpy_update_ms": 1e3 * t["numpy"],
        "production_vs_numpy": t["numpy"] / t["native"],
        "production_hsvs": sh.hsv_count,
        "production_atlas": [fast.height, fast.width],
        "production_uniform": maps.uniform,
        **{f"production_update_ms_lod_{size}": 1e3 * t[f"lod_{size}"] for size in LOD_VIEWS},
        "production_lod_levels": levels,
    }
    return out


def production(camera, key) -> dict:
    """Issue 13: one update at production size (scalp_groom(20000, 32) at the
    defaults: 400 clusters, ~294 K HSVs), native into the session's Images beside
    the numpy oracle, interleaved; and 100 K strands with the cluster cap lifted
    (~4 000 clusters): build seconds, its update and the memory its state holds."""
    db = hrir_db.build()
    out = _production_update(camera, key, db)  # its maps freed before the 100 K groom's are made
    groom = synthetic.scalp_groom(100000, 32)
    # the median of three (this shared machine's speed varies by a third from minute to minute)
    built = statistics.median(
        common.seconds(lambda: shells.build(cluster.build(groom, max_clusters=None), db_params=db.params))
        for _ in range(3)
    )
    tracemalloc.start()  # the same again, its memory traced (numpy reports its buffers)
    fit = cluster.build(groom, max_clusters=None)
    big = shells.build(fit, db_params=db.params)
    builder = satf.MapBuilder(big, db)
    big_images = satf.Images.new(builder.height, builder.width)
    session = {"lod": True, "cull": True}  # as the session makes it (its hidden sections' rings included)
    full_hd = dataclasses.replace(camera, width=1920, height=1080)
    shown = builder.update(full_hd, [key], into=big_images, **session).cluster_levels
    coarser = satf.MOVING_COARSER
    held, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out.update(
        {
            "groom100k_build_seconds": built,
            "groom100k_clusters": fit.count,
            "groom100k_hsvs": big.hsv_count,
            "groom100k_update_ms": median_ms(lambda: builder.update(camera, [key], into=big_images), runs=3),
            "groom100k_session_levels": list(builder.update(camera, [key], into=big_images, lod=True).levels),
            # as the session makes it (level of detail and cull on) at this camera's 256², where half the
            # clusters are at level 1 and so no hidden sections are looked for (satf.FINE_SHARE)
            "groom100k_update_ms_session": median_ms(
                lambda: builder.update(camera, [key], into=big_images, **session), runs=3
            ),
            # at 1080p (every cluster at level 0): the sections hidden behind the hair in front that the
            # session's update keeps (hrir.hidden), what finding them costs, and the update without them
            "groom100k_hidden_sections_1080p": builder.update(full_hd, [key], into=big_images, **session).hidden,
            "groom100k_sections": big.clusters * big.sections,
            "groom100k_hidden_ms_1080p": median_ms(lambda: builder.hidden_sections(full_hd), runs=3),
            **_with_and_without_hidden(builder, lambda: builder.update(full_hd, [key], into=big_images, **session)),
            # the viewport's update while its view moves (operators/live/viewport.py): every cluster's records at
            # the coarsest level, filling the rows of the meshes shown (those of the view at rest: level 0)
            "groom100k_update_ms_moving_1080p": median_ms(
                lambda: builder.update(full_hd, [key], into=big_images, shown=shown, coarser=coarser, **session),
                runs=3,
            ),
            "groom100k_state_mib": held / 2**20,
            "groom100k_peak_mib": peak / 2**20,
        }
    )
    return out


def _with_and_without_hidden(builder, session, runs: int = 3) -> dict:
    """The session's update at 1080p beside the same with the frustum alone (no
    hidden sections looked for), alternated run by run."""
    times = {True: [], False: []}
    for _ in range(runs):
        for hidden in (True, False):
            if not hidden:
                builder.hidden_sections = lambda camera: None
            try:
                times[hidden].append(common.seconds(session))
            finally:
                builder.__dict__.pop("hidden_sections", None)
    return {
        "groom100k_update_ms_session_1080p": 1e3 * statistics.median(times[True]),
        "groom100k_update_ms_session_1080p_frustum_only": 1e3 * statistics.median(times[False]),
    }


TWO_ROWS_AN_HSV = (3680, 2560)  # the production atlas before its rows were shared by neighbouring HSVs


def upload_300k(size) -> dict:
    """The upload at the production atlas `size` (hrir.satf.Images straight into
    Image.pixels, as operators/map_images.write does): one light's one image
    (slot 0 beside α), two lights' two images, beside the interleaving of two
    images the maps needed before they were written as the images' channels,
    and one light's image at the atlas of two rows an HSV (the layout before)."""
    import bpy

    h, w = size
    rng = np.random.default_rng(0)
    planes = [rng.random((h, w), dtype=np.float32) for _ in range(3)]
    images = satf.Images.new(h, w)
    images.channel(1)  # both buffers
    targets = [bpy.data.images.new(f"bench {n}", w, h, alpha=True, float_buffer=True) for n in range(2)]

    def channels(count):
        for target, rgba in list(zip(targets, (images.opacity, images.reflectance), strict=True))[:count]:
            target.pixels.foreach_set(rgba.ravel())
            target.update()

    def interleaved():
        rgba = np.zeros((h, w, 4), np.float32)
        rgba[..., 0] = planes[0]
        targets[0].pixels.foreach_set(rgba.ravel())
        rgba = np.zeros((h, w, 4), np.float32)
        rgba[..., 0], rgba[..., 1], rgba[..., 2], rgba[..., 3] = planes[1], planes[2], 1.0, 1.0
        targets[1].pixels.foreach_set(rgba.ravel())
        for target in targets:
            target.update()

    old_h, old_w = TWO_ROWS_AN_HSV
    before = satf.Images.new(old_h, old_w)
    old_target = bpy.data.images.new("bench before", old_w, old_h, alpha=True, float_buffer=True)

    def two_rows_an_hsv():
        old_target.pixels.foreach_set(before.opacity.ravel())
        old_target.update()

    t = common.interleaved(
        5,
        one_light=lambda: channels(1),
        two_lights=lambda: channels(2),
        interleaved=interleaved,
        two_rows_an_hsv=two_rows_an_hsv,
    )
    for target in (*targets, old_target):
        bpy.data.images.remove(target)
    return {
        "upload_ms_300k": 1e3 * t["one_light"],
        "upload_ms_300k_two_images": 1e3 * t["two_lights"],
        "upload_ms_300k_interleaved": 1e3 * t["interleaved"],
        "upload_ms_300k_two_rows_an_hsv": 1e3 * t["two_rows_an_hsv"],
        "upload_atlas": [h, w],
    }


def viewport_blocking(strands: int = 20000, runs: int = 5, capped: bool = True) -> dict:
    """How long the UI waits for one viewport update of a production-size groom
    in Blender (scalp_groom(strands, 32) at the default strands a cluster, the
    cluster cap lifted unless `capped`, the view at 1080p): the timer's update made on a worker thread
    (operators/live/background_update.py: the UI waits for the look and the upload
    alone) beside the same update made on the main thread, alternated; two views
    taken in turn, so every follow remakes the maps."""
    import importlib
    import math

    import bpy

    with common.registered_addon() as addon:
        viewport, jobs = addon.operators.live.viewport, addon.operators.live.background_update
        bpy.ops.wm.read_homefile(app_template="")
        sc = bpy.context.scene
        for o in list(sc.objects):
            if o.type == "MESH":
                bpy.data.objects.remove(o)
        g = synthetic.scalp_groom(strands, 32)
        obj = importlib.import_module("satf_hair.operators.adapters.curves").object_from_groom(bpy.context, g)
        obj.satf.max_clusters = obj.satf.max_clusters if capped else 0  # 0: no cap
        sc.camera.location, sc.camera.rotation_euler = (0.0, -0.9, 0.05), (1.57, 0.0, 0.0)
        started = time.perf_counter()
        assert bpy.ops.satf.build_clusters() == {"FINISHED"}  # as the artist's button runs it, maps included
        build_operator = time.perf_counter() - started
        rebuilt = _rebuilds(addon, jobs)
        f = 1.0 / math.tan(math.radians(20))
        proj = np.array([[f * 1080 / 1920, 0, 0, 0], [0, f, 0, 0], [0, 0, -1.0002, -0.02], [0, 0, -1, 0]])
        views = [_look_from(eye) for eye in ((0.9, -0.9, 0.3), (-0.9, -0.9, 0.3))]
        turn = itertools.cycle(views)
        viewport.follow(sc, next(turn), proj, 1920, 1080)  # warm: the images at the atlas size
        blocked = {"main_thread": [], "worker_thread": [], "worker_wall": []}
        for _ in range(runs):
            blocked["main_thread"].append(common.seconds(lambda: viewport.follow(sc, next(turn), proj, 1920, 1080)))
            started = time.perf_counter()
            look = common.seconds(lambda: viewport.follow(sc, next(turn), proj, 1920, 1080, background=True))
            jobs.wait()  # the UI goes on meanwhile
            made = time.perf_counter() - started
            upload = common.seconds(jobs.settle)
            blocked["worker_thread"].append(look + upload)
            blocked["worker_wall"].append(made + upload)
        viewport.follow(sc, None, None, 0, 0)
        clusters = len(obj.satf.shells_collection.objects)
        drag = {ui: _lamp_drag(sc, addon.operators.live.handlers, jobs, ui) for ui in (False, True)}
    ms = {k: 1e3 * statistics.median(v) for k, v in blocked.items()}
    name = f"viewport{strands // 1000}k"
    return {
        f"{name}_ui_blocked_ms_main_thread": ms["main_thread"],
        f"{name}_ui_blocked_ms_worker_thread": ms["worker_thread"],
        f"{name}_update_wall_ms_worker_thread": ms["worker_wall"],
        f"{name}_clusters": clusters,
        f"{name}_build_operator_seconds": build_operator,
        **{f"{name}_rebuild_{k}": v for k, v in rebuilt.items()},
        **{f"{name}_lamp_drag_{k}_in_step": v for k, v in drag[False].items()},
        **{f"{name}_lamp_drag_{k}_worker_thread": v for k, v in drag[True].items()},
    }


def _rebuilds(addon, jobs) -> dict:
    """Build Hair Shells again, as a script runs it (its first maps in step) and
    as the artist's button does (modal: the first maps made off the UI thread,
    operators/build_clusters.py `_first_maps`; the worker's part runs inline
    here in both): the operator's seconds, the main thread's in `_first_maps`,
    and for the modal run the maps' wait after the operator and their upload."""
    import bpy

    op, handlers = addon.operators.build_clusters.SATF_OT_build_clusters, addon.operators.live.handlers
    first_maps, spent = op._first_maps, []

    def timed(self, context, obj):
        started = time.perf_counter()
        try:
            return first_maps(self, context, obj)
        finally:
            spent.append(time.perf_counter() - started)

    op._first_maps = timed
    real = handlers.in_ui
    try:
        out = {"operator_seconds_maps_in_step": common.seconds(bpy.ops.satf.build_clusters)}
        out["first_maps_main_thread_seconds_in_step"] = spent.pop()
        handlers.in_ui, op._thread = (lambda: True), object()  # as the modal run in the UI leaves them
        out["operator_seconds_maps_off_ui_thread"] = common.seconds(bpy.ops.satf.build_clusters)
        out["first_maps_main_thread_seconds_off_ui_thread"] = spent.pop()
        out["maps_after_operator_seconds_off_ui_thread"] = common.seconds(jobs.wait)
        out["maps_upload_seconds_off_ui_thread"] = common.seconds(jobs.settle)
    finally:
        handlers.in_ui, op._thread, op._first_maps = real, None, first_maps
    return out


def _lamp_drag(sc, handlers, jobs, ui: bool, steps: int = 12) -> dict:
    """A lamp dragged (a depsgraph update every 1/60 s, as a mouse drag gives them):
    the UI's wait a step (the handler, and in the UI path the timer's
    refresh_wanted when no maps are in flight, as it runs there) and how long
    after the last step's update its maps are written, with the handlers' maps made in
    step or off the UI thread (handlers.in_ui, which the UI alone says)."""
    import bpy

    light = next(o for o in sc.objects if o.type == "LIGHT")
    z, real = light.location.z, handlers.in_ui
    handlers.in_ui = lambda: ui
    try:
        waits = []
        for i in range(steps):
            time.sleep(1 / 60)  # the mouse's next move
            light.location.z = z + 0.02 * (i + 1)
            last = time.perf_counter()
            wait = common.seconds(bpy.context.view_layer.update)
            if ui and not jobs.busy():
                wait += common.seconds(handlers.refresh_wanted)  # the timer's tick, due now
            waits.append(wait)
        while handlers._WANTED or jobs.busy():  # the timer's ticks until the last place's maps are made
            jobs.wait()
            handlers.refresh_wanted()
        jobs.settle()
        behind = time.perf_counter() - last
    finally:
        handlers.in_ui = real
        light.location.z = z
        bpy.context.view_layer.update()
    return {
        "ui_blocked_ms_median": 1e3 * statistics.median(waits),
        "ui_blocked_ms_max": 1e3 * max(waits),
        "maps_behind_ms": 1e3 * behind,
    }


def _look_from(eye, target=(0.0, 0.0, 0.05)) -> np.ndarray:
    """A view matrix (world to view) from eye toward target, z up, as a viewport's region_3d has it."""
    from mathutils import Matrix, Vector

    eye, target = Vector(eye), Vector(target)
    pose = Matrix.Translation(eye) @ (target - eye).to_track_quat("-Z", "Y").to_matrix().to_4x4()
    return np.array(pose.inverted())


def _sphere(centre, radius, rings=16, segments=32):
    """A UV sphere's triangles, the head the hair grows from."""
    from hrir.occluders import Occluders

    theta = np.linspace(0, np.pi, rings + 1)
    phi = np.linspace(0, 2 * np.pi, segments + 1)
    p = (
        np.stack(
            [
                np.sin(theta)[:, None] * np.cos(phi),
                np.sin(theta)[:, None] * np.sin(phi),
                np.cos(theta)[:, None] + 0 * phi,
            ],
            axis=-1,
        )
        * radius
        + centre
    )
    a, b, c, e = p[:-1, :-1], p[1:, :-1], p[1:, 1:], p[:-1, 1:]
    tri = np.concatenate([np.stack([a, b, c], -2).reshape(-1, 3, 3), np.stack([a, c, e], -2).reshape(-1, 3, 3)])
    return Occluders(tri, ("Head",))


def main():
    groom = synthetic.scalp_groom(21000, 32)
    fit = cluster.build(groom, clusters=40)
    out = shells.build(fit, sections=PAPER_SECTIONS)
    db = hrir_db.build()
    camera = Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0])
    key = Light("SUN", direction=[-0.3, 0.5, -1.0], name="Key")
    unlit_spot = Light("SPOT", position=[0, 0, 3], direction=[0, 0, 1], spot_angle=0.5, name="Away")
    no_shadow = Light("SUN", direction=[0.3, -0.5, -1.0], shadow=False, name="Fill")
    static_ms = 1e3 * common.seconds(lambda: satf.MapBuilder(out, db))
    builder = satf.MapBuilder(out, db)
    builder.update(camera, [key])  # warm
    stages = {}
    for _ in range(RUNS):
        for name, sec in builder.update(camera, [key]).seconds.items():
            stages.setdefault(name, []).append(1e3 * sec)
    lo, hi = groom.bounds()
    centre, radius = (lo + hi) / 2.0, float(np.linalg.norm(hi - lo)) / 2.0
    everything = [key, unlit_spot]
    planned = effects.plan(everything, centre, radius)
    through = global_shadow.GlobalShadow(out, db.params, axes=builder.axes)
    # an artist's scene: a sky and a head (a sphere under the roots) casting onto the hair
    d, _ = hrir_world.equirect_directions(64, 128)
    sky = hrir_world.from_equirect(np.clip(0.3 + d[..., 2:3], 0.05, None) * np.array([0.6, 0.7, 1.0]))
    head = _sphere(centre - np.array([0.0, 0.0, 0.6 * radius]), 0.5 * radius)
    scene_kw = {"world": sky, "world_through": True, "through": through, "occluders": head}
    builder.update(camera, [key], occluded_lights=frozenset({0}), **scene_kw)  # once per world and head
    # side by side, interleaved: each pair differs only in what the planner decided
    t = common.interleaved(
        RUNS,
        one_update=lambda: builder.update(camera, [key]),
        with_global_shadow=lambda: (
            through.forget(),  # a new light: splatted again
            builder.update(camera, [key], through=through, through_lights=frozenset({0})),
        ),
        with_global_shadow_kept=lambda: builder.update(camera, [key], through=through, through_lights=frozenset({0})),
        unplanned_two_lights=lambda: builder.update(camera, everything),
        planned_two_lights=lambda: builder.update(camera, planned.lights),
        shadow_for_fill=lambda: builder.update(camera, [no_shadow], shadow=True),
        no_shadow_for_fill=lambda: builder.update(camera, [no_shadow]),
        no_light=lambda: builder.update(camera, []),
        with_world_and_head=lambda: builder.update(camera, [key], occluded_lights=frozenset({0}), **scene_kw),
    )
    ms = {k: 1e3 * v for k, v in t.items()}
    per_frame = FRAMES * ms["one_update"]  # a static scene re-mapped every frame, against once
    figures = {
        "paper_scale_update_ms": ms["one_update"],
        "paper_scale_update_ms_world_and_occluders": ms["with_world_and_head"],
        "static_setup_ms": static_ms,
        "hsvs": out.hsv_count,
        "clusters": fit.count,
        "strands": groom.strand_count,
        "global_shadow_ms_per_light": ms["with_global_shadow"] - ms["one_update"],
        # a new view, the same light: its transmittance kept
        "global_shadow_ms_per_light_kept": ms["with_global_shadow_kept"] - ms["one_update"],
        "saved_ms_unreachable_light": ms["unplanned_two_lights"] - ms["planned_two_lights"],
        "saved_ms_light_without_shadows": ms["shadow_for_fill"] - ms["no_shadow_for_fill"],
        "saved_ms_no_light": ms["one_update"] - ms["no_light"],
        "saved_ms_static_scene_over_24_frames": per_frame - ms["one_update"],
    }
    figures.update({f"stage_ms_{k}": statistics.median(v) for k, v in stages.items()})
    figures.update(blender_frames())
    figures.update(viewport_blocking())
    figures.update(viewport_blocking(100000, runs=3, capped=False))
    figures.update(production(camera, key))
    figures.update(upload_300k(tuple(figures["production_atlas"])))
    settings = {
        "runs": RUNS,
        "groom": "hrir.synthetic.scalp_groom(21000, 32), cluster.build(clusters=40), shells defaults but 32 sections",
        "layers": out.layers,
        "sections": out.sections,
        "sectors": out.sectors,
        "db": db.params.as_dict(),
        "kappa": 0.05,
        "backend": "MapBuilder default (native, native/src/update.c); the numpy oracle: production_numpy_update_ms",
        "update": "MapBuilder.update: azimuths, eq. 6, blended look-ups, re and α atlases, eq. 12 "
        "(the paper's update; global shadows, which the planner adds for shadow-casting lights while "
        "clusters are seen through, are timed on their own: global_shadow_ms_per_light)",
        "uniform_fraction": builder.update(camera, [key]).uniform,
        "planner": planned.report(),
        "blender": "bpy 5.0.1, Mesa software GL: EEVEE frames are warm (second render), min of 2, 1 TAA sample",
    }
    targets = {
        "paper_scale_update_ms": "< 33",
        "paper_scale_update_ms_world_and_occluders": "< 33",
        "production_update_ms": "< 33",
        "groom100k_update_ms": "< 100",
        "upload_ms_300k": "< 33",
    }
    common.write("online", settings, figures, {"targets": targets, "ms": ms})
