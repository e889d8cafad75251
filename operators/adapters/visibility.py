"""The source curves' visibility while shells stand in for them in renders.

The shells never cast into EEVEE's shadow maps (transparent, double-sided,
redrawn every sample: 93 % of the shells' frame, DESIGN.md); their self-shadow
is in the maps. The hair's shadow on the rest of the scene (a head, shoulders)
comes from the source curves, kept in renders but invisible to the camera and
to every ray but shadow rays ("Hair Casts Shadows", on by default). With it
off, the curves are hidden in renders as before. Whatever was set before the
shells is saved and put back by Remove Shells.
"""

RAYS = ("visible_camera", "visible_diffuse", "visible_glossy", "visible_transmission", "visible_volume_scatter")


def _rays(obj) -> list[str]:
    return [r for r in RAYS if hasattr(obj, r)]


def save(source) -> None:
    """Remember the curves' own render visibility (before the first shells)."""
    s = source.satf
    s.source_was_hidden = source.hide_render
    s.source_rays = [bool(getattr(source, r, True)) for r in RAYS]
    s.source_casts = bool(getattr(source, "visible_shadow", True))


def stand_in(source) -> str:
    """Shells in renders instead of the curves: the curves hidden, or kept as an
    invisible shadow caster. Returns the phrase for the build report."""
    s = source.satf
    if not s.hide_source:
        return ""
    if s.hair_casts_shadows:
        source.hide_render = s.source_was_hidden
        for ray in _rays(source):
            setattr(source, ray, False)
        if hasattr(source, "visible_shadow"):
            source.visible_shadow = True
        return "; the curves are hidden from the camera and still cast the hair's shadow"
    source.hide_render = True
    return "; the curves are hidden in renders (Remove Shells shows them again)"


def restore(source) -> None:
    """The curves' render visibility as it was before the shells."""
    s = source.satf
    if not s.hide_source:
        return
    source.hide_render = s.source_was_hidden
    for ray, was in zip(RAYS, s.source_rays, strict=True):
        if hasattr(source, ray):
            setattr(source, ray, was)
    if hasattr(source, "visible_shadow"):
        source.visible_shadow = s.source_casts


def hidden_by_shells(source) -> bool:
    """Whether renders show the curves to the camera (False: the shells stand in)."""
    return source.hide_render or not getattr(source, "visible_camera", True)


def shells_cast_nothing(obj) -> None:
    """A shell object out of EEVEE's (and Cycles') shadow maps: the maps hold its shadow."""
    if hasattr(obj, "visible_shadow"):
        obj.visible_shadow = False


def render_plain_curves(source, plain: bool) -> None:
    """For side-by-side renders (demo, tests, benchmarks): the plain curves in
    renders instead of the shells (`plain`), or the shells standing in again."""
    if plain:
        restore(source)
    else:
        stand_in(source)
    source.satf.shells_collection.hide_render = plain
