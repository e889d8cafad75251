"""Settings saved in the .blend: `Scene.satf` (the DB resolution and its cache
file) and `Object.satf` (a groom's clusters and shells)."""

import bpy
from bpy.props import (
    BoolProperty,
    BoolVectorProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..hrir import cluster as hrir_cluster
from ..hrir import db as hrir_db
from ..hrir import lighting as hrir_lighting
from ..hrir import shading_settings
from ..hrir import shells as hrir_shells


def _maps_changed(settings, context):
    """κ, k_shadow, the shadow form or a toggle: the maps are remade, not the shells."""
    from ..operators.live import online

    online.appearance_changed(settings.id_data, maps=True)


def _shading_changed(settings, context):
    """A setting the maps do not depend on (hrir.shading_settings.Setting.maps):
    re-planned, the material written."""
    from ..operators.live import online

    online.appearance_changed(settings.id_data)


def _casting_changed(settings, context):
    """Hair Casts Shadows toggled: the curves' stand-in visibility follows at once."""
    from ..operators.adapters import visibility
    from ..operators.live import ownership

    source = settings.id_data
    if ownership.owns(source):
        visibility.stand_in(source)


_DECLARED = {s.prop_name: s for s in (*shading_settings.SETTINGS, *shading_settings.TOGGLES)}


def _declared(prop: str):
    """The slider, checkbox or menu of the declared setting or toggle the
    object's property `prop` holds (hrir/shading_settings.py): its label,
    description, default, range and unit from there; each marked `maps`
    remakes the maps, whose key holds them all (operators/live/online.py)."""
    s = _DECLARED[prop]
    update = _maps_changed if s.maps else _shading_changed
    common = {"name": s.label, "description": s.description, "default": s.default, "update": update}
    if s.choices:
        return EnumProperty(items=list(s.choices), **common)
    if isinstance(s.default, bool):
        return BoolProperty(**common)
    unit = {"": "NONE"}[s.unit]  # Blender's unit for the declared one
    return FloatProperty(min=s.minimum, soft_max=s.soft_max, unit=unit, **common)


_D = hrir_db.DBParams()


def _preset_chosen(settings, context):
    """Setting an accuracy preset sets the DB resolution it names."""
    if settings.accuracy_preset == "custom":
        return
    p = hrir_db.preset(settings.accuracy_preset)
    settings.db_samples, settings.db_angle_bins, settings.db_pixels, settings.db_grid = (
        p.samples,
        p.view_bins,
        p.pixels,
        p.grid,
    )


class SATF_SceneSettings(bpy.types.PropertyGroup):
    accuracy_preset: EnumProperty(
        name="Accuracy",
        description="A DB resolution whose cost and error the accuracy study measured",
        items=[
            ("draft", "Draft", "Small and fast to build"),
            ("default", "Default", "The default resolution"),
            ("high", "High", "More samples and angle bins"),
            ("custom", "Custom", "The resolution set below"),
        ],
        default="default",
        update=_preset_chosen,
    )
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
        description="About this many strands go into each generalized-cylinder cluster (at most Max Clusters)",
        default=hrir_cluster.STRANDS_PER_CLUSTER,
        min=1,
        soft_max=2000,
    )
    clusters: IntProperty(
        name="Clusters",
        description="The number of clusters; 0 lets Strands per Cluster decide",
        default=0,
        min=0,
        soft_max=2000,
        max=100000,
    )
    max_clusters: IntProperty(
        name="Max Clusters",
        description="At most this many clusters from Strands per Cluster (0: no cap). The panel shows the HSVs and map "
        "memory a setting costs; the on-line update's time grows with the HSVs",
        default=hrir_cluster.MAX_CLUSTERS,
        min=0,
        soft_max=10000,
        max=1000000,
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
    hide_source: BoolProperty(
        name="Hide Curves in Renders",
        description="Renders show the shells instead of the source curves to the camera (undone by Remove Shells)",
        default=True,
    )
    source_was_hidden: BoolProperty(
        name="Source Was Hidden", description="hide_render before the shells", default=False
    )
    source_rays: BoolVectorProperty(
        name="Source Ray Visibility",
        description="Camera, diffuse, glossy, transmission and volume ray visibility before the shells",
        size=5,
        default=(True,) * 5,
    )
    source_casts: BoolProperty(name="Source Cast Shadows", description="visible_shadow before the shells", default=True)
    hair_casts_shadows: BoolProperty(
        name="Hair Casts Shadows",
        description="The curves, hidden from the camera, cast the hair's shadow on the rest of the scene (the "
        "shells never cast: their self-shadowing is in the maps, and casting was most of EEVEE's frame)",
        default=True,
        update=_casting_changed,
    )
    groom_key: StringProperty(
        name="Groom Key", description="Names this groom's maps, material and light properties", default=""
    )
    k_shadow: _declared("k_shadow")
    shadow_form: _declared("shadow_form")
    kappa: _declared("kappa")
    scattering: _declared("scattering")
    use_lighting: _declared("use_lighting")
    use_shadows: _declared("use_shadows")
    global_shadows: _declared("global_shadows")
    level_of_detail: BoolProperty(
        name="Level of Detail",
        default=True,
        description="Clusters small on screen get maps made from every 2nd or 4th section's records and show "
        "a mesh over those sections only: the update's work and the triangles follow the screen (the accuracy "
        "study measures what it costs)",
        update=_maps_changed,
    )
    coarse_while_moving: BoolProperty(
        name="Coarse While the View Moves",
        default=True,
        description="While a viewport's view moves, make every cluster's records at the coarsest level of "
        "detail (filling the rows of the meshes shown) and the full maps once it rests: about two thirds of "
        "the update's time at 100 K strands. Needs Level of Detail; renders are never coarse",
    )
    see_through: _declared("see_through")

    def appearance(self) -> hrir_lighting.Appearance:
        """The shading: the curves' own Principled Hair (operators/adapters/hair_material.py,
        read afresh: a Shader Editor edit reaches the shells on the next
        refresh) and these settings."""
        from ..operators.adapters import hair_material

        own = {s.name: getattr(self, s.prop_name) for s in shading_settings.SETTINGS}
        return hrir_lighting.Appearance(fibre=hair_material.fibre_of(self.id_data), **own)


CLASSES = (SATF_SceneSettings, SATF_ObjectSettings)


def attach():
    bpy.types.Scene.satf = PointerProperty(type=SATF_SceneSettings)
    bpy.types.Object.satf = PointerProperty(type=SATF_ObjectSettings)
    # which hair object a shells collection was made for (operators/live/ownership.py)
    bpy.types.Collection.satf_owner = PointerProperty(
        name="SATF Owner", description="The hair object these shells were made for", type=bpy.types.Object
    )


def detach():
    del bpy.types.Collection.satf_owner
    del bpy.types.Object.satf
    del bpy.types.Scene.satf
