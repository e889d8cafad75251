"""Batch work from a command line (`python -m satf_hair ...`, or under
`blender -b`): render frames of a .blend through the pipeline, and bake a DB
ahead of renders. Prints progress lines; raises BatchError with a message on
any failure (the command line turns it into a non-zero exit); never writes
into the .blend.
"""

import re
import time
from pathlib import Path

import bpy

from ..hrir import db as hrir_db
from . import cache, online


class BatchError(Exception):
    """A batch job that cannot run as asked; the message says why."""


def parse_frames(text: str) -> list[int]:
    """'1-48', '7' or '1-10,20,30-32' as the list of frames."""
    frames = []
    for part in text.split(","):
        m = re.fullmatch(r"\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?", part)
        if not m:
            raise BatchError(f"--frames {text!r}: expected a frame, a range like 1-48, or a comma-separated list")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise BatchError(f"--frames {text!r}: the range {lo}-{hi} runs backwards")
        if hi - lo > 1_000_000:
            raise BatchError(f"--frames {text!r}: more than a million frames")
        frames.extend(range(lo, hi + 1))
    return frames


def output_path(pattern: str, frame: int) -> Path:
    """The pattern's run of '#' replaced by the zero-padded frame (Blender's
    convention); without one, the frame is added before the extension."""
    if "#" in pattern:
        return Path(re.sub(r"#+", lambda m: f"{frame:0{len(m.group(0))}d}", pattern, count=1))
    p = Path(pattern)
    return p.with_name(f"{p.stem}{frame:04d}{p.suffix or '.png'}")


def render(blend: str, frames: list[int] | None, output: str, say=print) -> list[Path]:
    """Render `frames` (default: the scene's range) of `blend` to `output`, maps
    refreshed per frame only where the camera, a light or the hair moved."""
    path = Path(blend)
    if not path.is_file():
        raise BatchError(f"{blend}: no such .blend file")
    try:
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    except RuntimeError as exc:
        raise BatchError(f"{blend}: Blender cannot open it ({exc})") from None
    scene = bpy.context.scene
    if frames is None:
        frames = list(range(scene.frame_start, scene.frame_end + 1))
    if scene.camera is None:
        raise BatchError(f"{blend}: the scene '{scene.name}' has no camera")
    grooms = online.grooms(scene)
    say(f"{path.name}: scene '{scene.name}', {len(frames)} frame(s), {len(grooms)} groom(s) with shells")
    written = []
    for n, frame in enumerate(frames, 1):
        started = time.perf_counter()
        before = {s.name: online.state_of(s).updates if online.state_of(s) else -1 for s in grooms}
        scene.frame_set(frame)  # the frame handler refreshes the maps where needed
        for source in grooms:
            if online.state_of(source) is None:
                raise BatchError(f"'{source.name}': its shells could not be restored for frame {frame}")
        target = output_path(output, frame)
        target.parent.mkdir(parents=True, exist_ok=True)
        scene.render.filepath = str(target)
        try:
            bpy.ops.render.render(write_still=True)
        except RuntimeError as exc:
            raise BatchError(f"frame {frame}: the render failed ({exc})") from None
        if not target.exists():
            raise BatchError(f"frame {frame}: nothing was written to {target}")
        maps = "".join(
            f"; {s.name}: maps {1e3 * online.state_of(s).seconds:.0f} ms"
            if online.state_of(s).updates != before[s.name]
            else f"; {s.name}: maps kept (nothing moved)"
            for s in grooms
        )
        say(f"[{n}/{len(frames)}] frame {frame} -> {target} ({time.perf_counter() - started:.1f} s{maps})")
        written.append(target)
    return written


def bake_db(preset: str, say=print) -> Path:
    """Build (or find) the DB of a named preset in the cache folder."""
    try:
        params = hrir_db.preset(preset)
    except ValueError as exc:
        raise BatchError(str(exc)) from None
    folder = cache.cache_folder()
    path = hrir_db.cache_path(folder, params)
    if path.exists():
        say(f"preset '{preset}': {path} is cached already")
    last = [0.0]

    def progress(done, total):
        now = time.perf_counter()
        if now - last[0] > 1.0 or done == total:
            last[0] = now
            say(f"  {done} / {total} samples")
        return False

    started = time.perf_counter()
    db = hrir_db.cached(folder, params, progress=progress)
    size = db.path.stat().st_size / 2**20
    say(f"preset '{preset}': {db.path} ({size:.1f} MiB, {time.perf_counter() - started:.1f} s)")
    return db.path
