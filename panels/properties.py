"""Settings saved in the .blend: `Scene.satf` (the DB resolution and its cache file)."""

import bpy
from bpy.props import IntProperty, PointerProperty, StringProperty

from ..hrir import db as hrir_db

_D = hrir_db.DBParams()


class SATF_SceneSettings(bpy.types.PropertyGroup):
    db_samples: IntProperty(
        name="Samples",
        description="Random cross sections traced into the database",
        default=_D.samples,
        min=1,
        soft_max=8192,
        max=1 << 20,
    )
    db_angle_bins: IntProperty(
        name="Angle Bins",
        description="View and light azimuth bins over a full turn",
        default=_D.view_bins,
        min=1,
        soft_max=64,
        max=720,
    )
    db_pixels: IntProperty(
        name="Record Pixels", description="Pixels across a sector in each record", default=_D.pixels, min=1, max=256
    )
    db_grid: IntProperty(
        name="Density Grid",
        description="Density samples along each side of a sector",
        default=_D.grid,
        min=2,
        max=256,
    )
    db_path: StringProperty(name="Database", description="The cached database file in use", subtype="FILE_PATH")


CLASSES = (SATF_SceneSettings,)


def attach():
    bpy.types.Scene.satf = PointerProperty(type=SATF_SceneSettings)


def detach():
    del bpy.types.Scene.satf
