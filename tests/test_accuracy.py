"""The accuracy presets and the study's metrics (bench/bench_study.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

from hrir import accuracy
from hrir import db as hrir_db

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import bench_study


def test_every_preset_is_described():
    for name in ("draft", "default", "high"):
        text = accuracy.describe(name)
        assert "MiB" in text and "build" in text
    with pytest.raises(ValueError, match="unknown DB preset"):
        accuracy.describe("ultra")


def test_ssim_and_psnr_behave():
    rng = np.random.default_rng(0)
    a = rng.random((40, 40))
    assert bench_study.ssim(a, a) == pytest.approx(1.0)
    assert bench_study.ssim(a, np.clip(a + rng.normal(0, 0.2, a.shape), 0, 1)) < 0.9
    img = np.zeros((8, 8, 4))
    img[..., :3] = rng.random((8, 8, 3))
    e = bench_study.errors(img, img)
    assert e["psnr_db"] == float("inf") and e["ssim"] == pytest.approx(1.0)


def test_the_pareto_front_keeps_only_undominated_settings():
    rows = [
        {"name": "a", "frame_ms": 1.0, "psnr_db": 20.0},
        {"name": "b", "frame_ms": 2.0, "psnr_db": 25.0},
        {"name": "c", "frame_ms": 3.0, "psnr_db": 24.0},  # slower and worse than b
        {"name": "d", "frame_ms": 0.5, "psnr_db": 10.0},
    ]
    assert bench_study.pareto(rows) == ["a", "b", "d"]


def test_presets_are_db_resolutions():
    assert hrir_db.preset("default") == hrir_db.DBParams()
    assert hrir_db.preset("draft").record_bytes() < hrir_db.preset("high").record_bytes()
