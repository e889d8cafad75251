"""Where the extension keeps its HRIR-DB cache, and the DB settings of a scene."""

import os
import tempfile
from pathlib import Path

import bpy

from ...hrir import db as hrir_db
from ...hrir import db_cache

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


def say_unsaved(message: str) -> None:
    """A cache folder that cannot hold the DB (read-only, full): said once, in the log."""
    print(f"SATF Hair: {message}")


_FIXED = {"path": None, "db": None}  # a DB file this process must use (a farm worker's), loaded once


def use_db(path) -> None:
    """Use the DB file at `path` for every groom and never build one (a farm
    worker: the client built or found it); None goes back to the cache."""
    _FIXED.update(path=None if path is None else Path(path), db=None)


def scene_db(scene):
    """The scene's DB: the fixed file when one is set (its parameters must be the
    scene's), else found in or built into the cache folder."""
    params = scene_params(scene)
    if _FIXED["path"] is None:
        return db_cache.cached(cache_folder(), params, unsaved=say_unsaved)
    if _FIXED["db"] is None:
        _FIXED["db"] = hrir_db.load(_FIXED["path"])
    db = _FIXED["db"]
    if db.params != params:
        raise hrir_db.DBError(f"{_FIXED['path']}: built for {db.params}, the scene asks for {params}")
    return db
