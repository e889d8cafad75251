"""A groom object through the arrays of the pipeline with its own settings:
curves → Groom → clusters → shells (used by the operators, by the on-line
phase when a file is opened, and by batch renders)."""

from ...hrir import cluster, shells
from . import curves


def read_groom(context, obj):
    """The object's evaluated curves as a Groom (on the main thread: it reads bpy data)."""
    curves.check_source(obj)
    return curves.groom_from_object(obj, context.evaluated_depsgraph_get(), skip_bad=obj.satf.skip_bad)


def settings_of(obj) -> dict:
    """The object's cluster and shell settings as plain values (safe to hand to a thread)."""
    s = obj.satf
    return {
        "clusters": {
            "clusters": s.clusters or None,
            "strands_per_cluster": None if s.clusters else s.strands_per_cluster,
            "max_clusters": s.max_clusters or None,
            "seed": s.seed,
        },
        "shells": {
            "layers": s.layers,
            "sections": s.sections,
            "sectors": s.sectors,
            "v_core": s.core_radius,
            "strand_width": s.strand_width,
        },
    }


def cost(obj, pixels: int) -> dict:
    """What the object's settings cost before they are built: clusters, HSVs,
    and the bytes of one float map atlas (records of `pixels`, one row a sector)."""
    s = settings_of(obj)
    c = s["clusters"]
    strands = len(obj.data.curves)
    count = cluster.cluster_count(max(1, strands), c["clusters"], c["strands_per_cluster"], c["max_clusters"])
    sh = s["shells"]
    hsvs = count * sh["layers"] * (sh["sections"] - 1) * sh["sectors"]
    rows = count * sh["layers"] * sh["sections"] * sh["sectors"]
    return {"clusters": count, "hsvs": hsvs, "map_bytes": rows * pixels * 4}


def fit(groom, settings: dict, step=lambda done: None, previous=None):
    """Clusters and shells from a Groom: no bpy, so it may run on a worker thread.
    With `previous` clusters of the same strands only the cylinders are refitted."""
    if previous is not None and previous.groom.strand_count == groom.strand_count:
        clusters = cluster.refit(previous, groom)
    else:
        clusters = cluster.build(groom, **settings["clusters"])
    step(2)
    out = shells.build(clusters, **settings["shells"])
    step(3)
    return clusters, out


def build_for_object(context, obj, step=lambda done: None, previous=None):
    """Groom, clusters and shells of `obj` with its own settings (obj.satf);
    `step(n)` is told after each stage (1: curves read, 2: clusters, 3: shells)."""
    groom = read_groom(context, obj)
    step(1)
    clusters, out = fit(groom, settings_of(obj), step, previous)
    return groom, clusters, out
