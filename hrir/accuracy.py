"""The accuracy presets an artist picks from (draft / default / high): the DB
resolution of each and what it costs and gives, as measured by the accuracy
study (bench/bench_study.py writes accuracy_presets.json beside this file)."""

from __future__ import annotations

import json
from pathlib import Path

from . import db as hrir_db

TABLE = Path(__file__).with_name("accuracy_presets.json")


def table() -> dict:
    """preset -> measured figures (on-line ms, PSNR and SSIM against the exact
    reference, DB MiB, build estimate); empty when the study has not run."""
    try:
        return json.loads(TABLE.read_text())["presets"]
    except (OSError, ValueError, KeyError):
        return {}


def describe(preset: str) -> str:
    """One line for the panel: what the preset costs and gives, from the study."""
    params = hrir_db.preset(preset)
    row = table().get(preset)
    size = params.record_bytes() / 2**20
    build = hrir_db.estimate_seconds(params)
    if row is None:
        return f"{size:.0f} MiB, builds in ~{build:.1f} s (no study figures yet)"
    return (
        f"{size:.0f} MiB, ~{build:.1f} s build, ~{row['online_ms']:.0f} ms/update, "
        f"{row['psnr_db']:.1f} dB / SSIM {row['ssim']:.2f} vs exact"
    )
