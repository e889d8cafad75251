"""Batch work from a command line (`python -m satf_hair ...`, or under
`blender -b`): render frames of a .blend through the pipeline, and bake a DB
ahead of renders. Prints progress lines; raises BatchError with a message on
any failure (the command line turns it into a non-zero exit); never writes
into the .blend.
"""

import collections
import os
import re
import signal
import tempfile
import threading
import time
from pathlib import Path

import bpy

from ...hrir import db as hrir_db
from ...hrir import db_cache
from ..adapters import cache
from ..live import session


class BatchError(Exception):
    """A batch job that cannot run as asked; the message says why."""


class Interrupted(BatchError):
    """SIGINT or SIGTERM stopped the job at a frame boundary; `signum` says which."""

    def __init__(self, signum: int, message: str):
        super().__init__(message)
        self.signum = signum


MAX_FRAMES = 1_000_000
# Blender's frame range (MINAFRAME / MAXFRAME, ±1 048 574): a frame past it renders the
# clamped frame under its own number.
_FRAME = bpy.types.Scene.bl_rna.properties["frame_current"]
FRAME_RANGE = (_FRAME.hard_min, _FRAME.hard_max)


def parse_frames(text: str) -> list[int]:
    """'1-48', '7' or '1-10,20,30-32' as the list of frames (at most MAX_FRAMES in all)."""
    frames = []
    for part in text.split(","):
        m = re.fullmatch(r"\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?", part)
        if not m:
            raise BatchError(f"--frames {text!r}: expected a frame, a range like 1-48, or a comma-separated list")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise BatchError(f"--frames {text!r}: the range {lo}-{hi} runs backwards")
        if len(frames) + (hi - lo + 1) > MAX_FRAMES:  # counted before the list is made
            raise BatchError(f"--frames {text!r}: more than {MAX_FRAMES:,} frames")
        frames.extend(range(lo, hi + 1))
    return frames


def checked_frames(frames: list[int], say=print) -> list[int]:
    """Each frame once, in the order asked, and each in Blender's range: a frame
    past it would be written under its own number with the clamped frame's image,
    and a repeat renders one image twice (a farm lost a chunk to it); repeats are
    said and dropped."""
    lo, hi = FRAME_RANGE
    outside = [f for f in frames if not lo <= f <= hi]
    if outside:
        raise BatchError(f"frame {outside[0]} is outside Blender's frame range ({lo:,} to {hi:,})")
    once = list(dict.fromkeys(frames))
    if len(once) < len(frames):
        repeated = sorted(f for f, n in collections.Counter(frames).items() if n > 1)
        say(f"frame(s) {listed(repeated)} asked more than once: each is rendered once ({len(once)} frame(s))")
    return once


def listed(frames: list[int], most: int = 10) -> str:
    """The first `most` frames, and how many there are when that is not all."""
    shown = ", ".join(map(str, frames[:most]))
    return shown if len(frames) <= most else f"{shown}, … ({len(frames)} in all)"


def check_output_folder(folder: Path) -> None:
    """Made and written to once before any frame renders, so that a folder that
    cannot hold the frames is named with its cause instead of every frame failing."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".satf-write-test-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        cause = "it is not a folder" if folder.exists() and not folder.is_dir() else exc.strerror or str(exc)
        raise BatchError(f"--output: cannot write frames in {folder}: {cause}") from None


# The image formats an --output extension chooses (Blender's file_format names).
FORMATS = {
    ".png": "PNG",
    ".jpg": "JPEG",
    ".jpeg": "JPEG",
    ".exr": "OPEN_EXR",
    ".tif": "TIFF",
    ".tiff": "TIFF",
    ".bmp": "BMP",
    ".tga": "TARGA",
    ".webp": "WEBP",
    ".hdr": "HDR",
    ".jp2": "JPEG2000",
    ".dpx": "DPX",
    ".cin": "CINEON",
    ".rgb": "IRIS",
}


def _is_folder(pattern: str) -> bool:
    """An --output that names a folder (a trailing separator, or one that exists)."""
    return pattern.endswith(("/", os.sep)) or Path(pattern).is_dir()


def output_path(pattern: str, frame: int, extension: str = ".png") -> Path:
    """The pattern's last run of '#' in the file name replaced by the zero-padded
    frame (Blender's convention; a '#' in a folder name is part of the name);
    without one, the frame is added before the extension. A pattern ending in a
    separator, or naming a folder, gets the frame as its file name. `extension`
    is used where the pattern has none."""
    if _is_folder(pattern):
        return Path(pattern) / f"{frame:04d}{extension}"
    p = Path(pattern)
    name = p.name
    runs = list(re.finditer(r"#+", name))
    if runs:
        run = runs[-1]
        name = f"{name[: run.start()]}{frame:0{len(run.group(0))}d}{name[run.end() :]}"
        named = p.with_name(name)
        return named if named.suffix else named.with_name(named.name + extension)
    return p.with_name(f"{p.stem}{frame:04d}{p.suffix or extension}")


def choose_format(scene, pattern: str) -> tuple[str, str]:
    """Set the scene's image format from the --output extension (or keep the
    .blend's); returns (extension, a phrase saying which and why)."""
    suffix = "" if _is_folder(pattern) else Path(pattern.replace("#", "0")).suffix.lower()
    settings = scene.render.image_settings
    if suffix:
        if suffix not in FORMATS:
            known = ", ".join(FORMATS)
            raise BatchError(f"--output {pattern!r}: {suffix!r} is not an image format; use one of {known}")
        if hasattr(settings, "media_type"):  # Blender 5: image, multi-layer or video
            settings.media_type = "IMAGE"
        settings.file_format = FORMATS[suffix]
        return suffix, f"{FORMATS[suffix]} (from the {suffix} extension)"
    if settings.file_format == "FFMPEG":
        raise BatchError(f"--output {pattern!r}: the .blend renders a movie; give an image extension such as .png")
    return scene.render.file_extension, f"{settings.file_format} (the .blend's output format; no extension given)"


class Signals:
    """SIGINT and SIGTERM only set a flag while frames render: the job stops at the
    next frame boundary (a KeyboardInterrupt inside a render callback was
    swallowed by Blender and every frame rendered anyway). `on_signal(signum)`
    is told too (a farm job cancels its tasks)."""

    def __init__(self, on_signal=None):
        self.received = None
        self._before = {}
        self._on_signal = on_signal

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._before[sig] = signal.signal(sig, self._note)
        return self

    def _note(self, signum, _frame):
        self.received = signum
        if self._on_signal is not None:
            self._on_signal(signum)

    def __exit__(self, *_):
        for sig, handler in self._before.items():
            signal.signal(sig, handler)

    def check(self, done: int, total: int) -> None:
        if self.received is not None:
            name = signal.Signals(self.received).name
            raise Interrupted(self.received, f"{name}: stopped after {done} of {total} frame(s)")


def _render_frame(scene, frame: int, target: Path) -> None:
    """Render the current frame to a temporary name beside `target`, then rename it:
    `target` is never a partial frame. A still is written to the exact file path
    (no '#' in it, no extension added), so the temporary is where it lands."""
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.with_name(f".{target.name}.partial-{os.getpid()}{target.suffix}")
    scene.render.use_file_extension = False
    scene.render.filepath = str(temporary)
    try:
        bpy.ops.render.render(write_still=True)
        if not temporary.is_file():
            raise BatchError(f"frame {frame}: nothing was written (expected {temporary})")
        os.replace(temporary, target)
    except RuntimeError as exc:
        raise BatchError(f"frame {frame}: the render failed ({exc})") from None
    finally:
        temporary.unlink(missing_ok=True)


def _restored(grooms, frame: int) -> None:
    """Every groom's shells are ready for `frame`, or a BatchError with the real cause."""
    for source in grooms:
        if session.state_of(source) is None:
            cause = session.problem_of(source) or "no reason was recorded"
            raise BatchError(f"'{source.name}': its shells could not be restored for frame {frame}: {cause}")


def open_scene(blend: str):
    """Open the .blend (never to be written) and return its scene, which must have
    a camera: the batch's, the farm client's and each farm renderer's start."""
    path = Path(blend)
    if not path.is_file():
        raise BatchError(f"{blend}: no such .blend file")
    try:
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    except RuntimeError as exc:
        raise BatchError(f"{blend}: Blender cannot open it ({exc})") from None
    scene = bpy.context.scene
    if scene.camera is None:
        raise BatchError(f"{blend}: the scene '{scene.name}' has no camera")
    return scene


def render(blend: str, frames: list[int] | None, output: str, say=print) -> list[Path]:
    """Render `frames` (default: the scene's range) of `blend` to `output`, maps
    refreshed per frame only where the camera, a light or the hair moved. SIGINT
    and SIGTERM stop it between frames (Interrupted); the .blend is never written."""
    path = Path(blend)
    if frames is not None:
        frames = checked_frames(frames, say)
    scene = open_scene(blend)
    if frames is None:
        frames = list(range(scene.frame_start, scene.frame_end + 1))
    # '//' is the .blend's folder, as in Blender; any other relative path the working folder's
    pattern = os.path.abspath(bpy.path.abspath(os.path.expanduser(output)))
    extension, why = choose_format(scene, pattern)
    if frames:
        check_output_folder(output_path(pattern, frames[0], extension).parent)
    grooms = session.grooms(scene)
    say(f"{path.name}: scene '{scene.name}', {len(frames)} frame(s), {len(grooms)} groom(s) with shells, {why}")
    written = []
    with Signals() as signals:
        for n, frame in enumerate(frames, 1):
            signals.check(n - 1, len(frames))
            started = time.perf_counter()
            before = {s.name: session.state_of(s).updates if session.state_of(s) else -1 for s in grooms}
            scene.frame_set(frame)  # the frame handler refreshes the maps where needed
            _restored(grooms, frame)
            target = output_path(pattern, frame, extension)
            _render_frame(scene, frame, target)
            maps = "".join(
                f"; {s.name}: maps {1e3 * session.state_of(s).seconds:.0f} ms"
                if session.state_of(s).updates != before[s.name]
                else f"; {s.name}: maps kept (nothing moved)"
                for s in grooms
            )
            say(f"[{n}/{len(frames)}] frame {frame} -> {target} ({time.perf_counter() - started:.1f} s{maps})")
            written.append(target)
        signals.check(len(frames), len(frames))
    return written


def bake_db(preset: str, say=print) -> Path:
    """Build (or find) the DB of a named preset in the cache folder."""
    try:
        params = hrir_db.preset(preset)
    except ValueError as exc:
        raise BatchError(str(exc)) from None
    folder = cache.cache_folder()
    path = db_cache.cache_path(folder, params)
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
    db = db_cache.cached(folder, params, progress=progress)
    size = db.path.stat().st_size / 2**20
    say(f"preset '{preset}': {db.path} ({size:.1f} MiB, {time.perf_counter() - started:.1f} s)")
    return db.path
