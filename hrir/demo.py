"""The main job until the whole pipeline exists: build (or load) the default
HRIR-DB and write `out/demo.png`, a picture of a few of its records.

Each row is one random sector: its density grid, then its reflectance e and
opacity alpha records for every view bin (one row of pixels per view bin,
light at bin 0), each scaled up for viewing.

Run as `python -m hrir.demo` (the README's `make demo`).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from . import db as hrir_db

SCALE = 8
ROWS = 6


def _tile(values: np.ndarray, height: int, width: int) -> np.ndarray:
    """Nearest-neighbour upscale of a 2-D array to height x width, normalized to [0, 1]."""
    top = float(values.max())
    norm = values / top if top > 0 else values
    rows = np.minimum((np.arange(height) * values.shape[0]) // height, values.shape[0] - 1)
    cols = np.minimum((np.arange(width) * values.shape[1]) // width, values.shape[1] - 1)
    return norm[np.ix_(rows, cols)]


def picture(db: hrir_db.HRIRDB, rows: int = ROWS) -> np.ndarray:
    """An RGB float image of `rows` samples, chosen from sparse to dense."""
    p = db.params
    order = np.argsort(db.features()[:, 0])
    chosen = order[np.linspace(len(order) // 8, len(order) - 1, rows).astype(int)]
    records = db.records()
    side = max(p.grid, p.view_bins, p.pixels) * SCALE
    gap = 4
    image = np.full((rows * (side + gap) + gap, 3 * (side + gap) + gap, 3), 0.08, np.float32)
    for r, index in enumerate(chosen):
        density, _, _ = hrir_db.sample(p, int(index))
        tiles = (
            (_tile(density[::-1], side, side), (1.0, 0.85, 0.6)),
            (_tile(records[index, :, 0, 0, :], side, side), (1.0, 1.0, 1.0)),
            (_tile(records[index, :, 0, 1, :], side, side), (0.6, 0.8, 1.0)),
        )
        y = gap + r * (side + gap)
        for c, (tile, tint) in enumerate(tiles):
            x = gap + c * (side + gap)
            image[y : y + side, x : x + side] = tile[..., None] * np.array(tint, np.float32)
    return image


def write_png(path: Path, image: np.ndarray) -> None:
    """8-bit sRGB PNG through OpenImageIO."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = oiio.ImageBuf(oiio.ImageSpec(image.shape[1], image.shape[0], 3, oiio.FLOAT))
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(image))
    buf = oiio.ImageBufAlgo.colorconvert(buf, "linear", "sRGB")
    if not buf.write(str(path), oiio.UINT8):
        raise OSError(f"cannot write {path}: {buf.geterror()}")


def main(argv: list[str] | None = None) -> int:
    out = Path("out")
    started = time.perf_counter()

    def progress(done, total):
        print(f"\rHRIR-DB: {done}/{total} samples", end="", flush=True)

    db = hrir_db.cached(out / "cache", progress=progress)
    print(f"\nHRIR-DB {db.path} ({db.params.samples} samples) ready in {time.perf_counter() - started:.2f} s")
    write_png(out / "demo.png", picture(db))
    print(f"wrote {out / 'demo.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
