"""Settings saved in the .blend: `Scene.satf` (the DB resolution and its cache
file) and `Object.satf` (a groom's clusters and shells)."""

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from ..hrir import db as hrir_db
from ..hrir import shells as hrir_shells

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


class SATF_ObjectSettings(bpy.types.PropertyGroup):
    strands_per_cluster: IntProperty(
        name="Strands per Cluster",
        description="About this many strands go into each generalized-cylinder cluster (at most 400 clusters)",
        default=50,
        min=1,
        soft_max=2000,
    )
    seed: IntProperty(name="Seed", description="Seed of the clustering (same seed, same clusters)", default=0, min=0)
    layers: IntProperty(
        name="Layers", description="Shell layers per cluster", default=hrir_shells.LAYERS, min=1, max=64
    )
    sections: IntProperty(
        name="Sections",
        description="Cross sections along each cluster (HSV rows + 1)",
        default=hrir_shells.SECTIONS,
        min=2,
        max=1024,
    )
    sectors: IntProperty(
        name="Sectors", description="Sectors around each cluster", default=hrir_shells.SECTORS, min=3, max=256
    )
    core_radius: FloatProperty(
        name="Core Radius",
        description="Relative radius of the transparent, empty core of each cluster",
        default=hrir_shells.V_CORE,
        min=0.0,
        max=0.95,
        subtype="FACTOR",
    )
    strand_width: FloatProperty(
        name="Strand Width",
        description="Gaussian width of a strand in a sector's units (a guide strand stands for many hairs)",
        default=hrir_shells.STRAND_WIDTH,
        min=0.001,
        max=1.0,
    )
    skip_bad: BoolProperty(
        name="Skip Bad Strands",
        description="Leave out strands with NaN points, fewer than two points or no length, instead of stopping",
        default=False,
    )
    shells_collection: PointerProperty(
        name="Shells", description="The collection generated for this groom", type=bpy.types.Collection
    )


CLASSES = (SATF_SceneSettings, SATF_ObjectSettings)


def attach():
    bpy.types.Scene.satf = PointerProperty(type=SATF_SceneSettings)
    bpy.types.Object.satf = PointerProperty(type=SATF_ObjectSettings)


def detach():
    del bpy.types.Object.satf
    del bpy.types.Scene.satf
