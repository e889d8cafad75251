"""A groom object through the arrays of the pipeline with its own settings:
curves → Groom → clusters → shells (used by the operators, by the on-line
phase when a file is opened, and by batch renders)."""

from ..hrir import cluster, shells
from . import curves

STEPS = 3


def build_for_object(context, obj, step=lambda done: None):
    """Groom, clusters and shells of `obj` with its own settings (obj.satf);
    `step(n)` is told after each of the STEPS stages."""
    curves.check_source(obj)
    s = obj.satf
    groom = curves.groom_from_object(obj, context.evaluated_depsgraph_get(), skip_bad=s.skip_bad)
    step(1)
    fit = cluster.build(groom, strands_per_cluster=s.strands_per_cluster, seed=s.seed)
    step(2)
    out = shells.build(
        fit, layers=s.layers, sections=s.sections, sectors=s.sectors, v_core=s.core_radius, strand_width=s.strand_width
    )
    step(3)
    return groom, fit, out
