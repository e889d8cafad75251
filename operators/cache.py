"""Where the extension keeps its HRIR-DB cache, and the DB settings of a scene."""

import os
import tempfile
from pathlib import Path

import bpy

from ..hrir import db as hrir_db

ADDON_PACKAGE = __package__.rpartition(".")[0]


def preferences():
    """The extension's preferences, or None when it runs unregistered as a module."""
    addon = bpy.context.preferences.addons.get(ADDON_PACKAGE)
    return addon.preferences if addon else None


def cache_folder() -> Path:
    """The preference's folder, else the extension's user directory, else a temp one."""
    prefs = preferences()
    if prefs and prefs.cache_dir:
        return Path(bpy.path.abspath(prefs.cache_dir))
    try:
        return Path(bpy.utils.extension_path_user(ADDON_PACKAGE, path="hrir-cache", create=True))
    except (ValueError, KeyError):  # not installed as an extension (scripts, batch, tests)
        if os.environ.get("BLENDER_USER_RESOURCES"):
            return Path(os.environ["BLENDER_USER_RESOURCES"]) / "satf_hair" / "hrir-cache"
        base = os.environ.get("XDG_CACHE_HOME") or (
            Path.home() / ".cache" if Path.home().is_dir() else tempfile.gettempdir()
        )
        return Path(base) / "satf_hair" / "hrir-cache"


def scene_params(scene) -> hrir_db.DBParams:
    """The DB parameters chosen in the scene's settings (the rest at their defaults)."""
    s = scene.satf
    return hrir_db.DBParams(
        samples=s.db_samples, view_bins=s.db_angle_bins, light_bins=s.db_angle_bins, pixels=s.db_pixels, grid=s.db_grid
    )
