"""The effects planner: from the scene and the user's toggles, which on-line
stages and terms run, each decision with its reason (the user asked to
simulate only the effects a scene calls for).

It reads plain data (hrir.scene lights, the hair's bounding sphere, what is
animated) so that it is tested without Blender; the operators fill it in from
the scene and show its decisions in the panel and the log.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import dual_scattering
from .lighting import Appearance
from .scene import Light
from .shading_settings import TOGGLES

MAX_LIGHTS = 4  # light slots in the node material


@dataclasses.dataclass(frozen=True)
class Decision:
    effect: str
    runs: bool
    reason: str

    def __str__(self) -> str:
        return f"{self.effect}: {'on' if self.runs else 'off'} ({self.reason})"


@dataclasses.dataclass(frozen=True)
class Plan:
    lights: list  # the lights that are simulated, at most MAX_LIGHTS
    shadow: bool  # whether the self-shadow map is made
    per_frame: bool  # whether maps are remade on every frame of a range
    appearance: Appearance  # the user's, with the terms that do not run set to 0
    decisions: list
    through: frozenset = frozenset()  # indices into `lights` that get global shadows
    world: object = None  # the hrir.world.World that lights the hair, or None (black, or lighting off)
    occluded: frozenset = frozenset()  # indices into `lights` whose light other objects can block
    world_through: bool = False  # whether the world's light gets the hair's global shadows

    def report(self) -> str:
        return "\n".join(str(d) for d in self.decisions)


_TOGGLE = {t.name: t for t in TOGGLES}


@dataclasses.dataclass(frozen=True)
class Toggles:
    """What the user switched on (hrir.shading_settings.TOGGLES: their defaults)."""

    lighting: bool = _TOGGLE["lighting"].default
    shadows: bool = _TOGGLE["shadows"].default
    global_shadows: str = _TOGGLE["global_shadows"].default  # "auto": where the layers' own shadow cannot do
    see_through: bool = _TOGGLE["see_through"].default  # both sides of each cluster's layers drawn (hrir.composite)

    @classmethod
    def of(cls, settings) -> Toggles:
        """The toggles an object's settings hold (their TOGGLES properties)."""
        return cls(**{t.name: getattr(settings, t.prop_name) for t in TOGGLES})


def reaches(light: Light, centre: np.ndarray, radius: float) -> tuple[bool, str]:
    """Whether `light` can light any point of the sphere (centre, radius), and why not."""
    if not (light.strength > 0 and np.max(light.colour) > 0):
        return False, "its strength or colour is zero"
    if light.kind == "SUN":
        return True, "a sun reaches everything"
    d = np.asarray(centre, np.float64) - light.position
    dist = float(np.linalg.norm(d))
    if light.cutoff is not None and dist - radius > light.cutoff:
        return False, f"the hair is {dist - radius:.3g} away, past its custom distance {light.cutoff:.3g}"
    if dist <= radius:
        return True, "it is inside the hair's bounds"
    if light.kind == "SPOT":
        off_axis = np.arccos(np.clip(d @ light.direction / dist, -1.0, 1.0))
        if off_axis - np.arcsin(min(1.0, radius / dist)) > 0.5 * light.spot_angle:
            return False, "the hair is outside its cone"
    if light.kind == "AREA" and d @ light.direction < -radius:
        return False, "the hair is behind it"
    return True, "the hair is in its reach"


def plan(
    lights: list[Light],
    hair_centre,
    hair_radius: float,
    look: Appearance | None = None,
    toggles: Toggles | None = None,
    animated: dict | None = None,
    eye=None,
    world=None,
    occluders: int = 0,
    own_depth: bool = False,
) -> Plan:
    """Decide what runs. `animated` says which of "camera", "lights", "hair" move
    over the frame range (absent: nothing moves); `eye` is the camera position
    (for which lights are behind the hair); `world` an hrir.world.World (None:
    none); `occluders` how many triangles of other objects cast shadows;
    `own_depth` whether the shells know their strands' optical depth (then a
    cluster can shade itself in its global shadows, hrir.global_shadow). Each
    decision is one step below, in the order the panel lists them."""
    look = look or Appearance()
    toggles = toggles or Toggles()
    decisions = []
    used = _lights_used(lights, hair_centre, hair_radius, toggles, decisions)
    lit_by_world = _world_lights(world, toggles, decisions)
    later = []  # the global shadows' decisions, listed after the maps' own
    through = _global_shadows(used, look, toggles, eye, hair_centre, later)
    world_through = lit_by_world and _world_through(look, toggles, later)
    own = own_depth and _all_through(used, through, lit_by_world, world_through)
    shadow = _self_shadow(used, lit_by_world, look, toggles, decisions, own)
    _scattering(used, lit_by_world, look, decisions)
    moving = sorted(k for k, v in (animated or {}).items() if v)
    why = (
        f"{', '.join(moving)} move(s) over the frame range"
        if moving
        else "camera, lights and hair are static: maps made once"
    )
    decisions.append(Decision("maps every frame", bool(moving), why))
    decisions.extend(later)
    occluded = _occluded(used, occluders, hair_centre, hair_radius, decisions)
    adjusted = dataclasses.replace(look, k_shadow=look.k_shadow if shadow else 0.0)
    return Plan(
        used,
        shadow,
        bool(moving),
        adjusted,
        decisions,
        frozenset(through),
        world if lit_by_world else None,
        frozenset(occluded),
        world_through,
    )


def _lights_used(lights, hair_centre, hair_radius, toggles: Toggles, decisions: list) -> list[Light]:
    """The lights simulated, in the scene's order: those that reach the hair, the
    MAX_LIGHTS strongest of them."""
    if not toggles.lighting:
        decisions.append(Decision("lighting", False, "switched off: the hair shows its opacity only"))
        return []
    if not lights:
        decisions.append(Decision("lighting", False, "no light in the scene: no lighting or shadow maps"))
        return []
    reach = {id(li): reaches(li, hair_centre, hair_radius) for li in lights}
    used = [li for li in lights if reach[id(li)][0]]
    if len(used) > MAX_LIGHTS:
        used = sorted(used, key=lambda li: -float(li.strength * np.max(li.colour)))[:MAX_LIGHTS]
    for light in lights:
        ok, why = reach[id(light)]
        if ok and light not in used:
            ok, why = False, f"only the {MAX_LIGHTS} strongest lights are simulated"
        decisions.append(Decision(f"light '{light.name}'", ok, why))
    used = [li for li in lights if li in used]  # the scene's order
    decisions.append(Decision("lighting", bool(used), f"{len(used)} light(s) reach the hair"))
    return used


def _world_lights(world, toggles: Toggles, decisions: list) -> bool:
    """Whether the world's light is simulated."""
    if world is None or world.dark:
        decisions.append(Decision("world light", False, "the world is black" if world is not None else "no world"))
        return False
    if not toggles.lighting:
        decisions.append(Decision("world light", False, "lighting is switched off"))
        return False
    note = f"; {world.note}" if world.note else ""
    decisions.append(Decision("world light", True, f"radiance from the world's {world.source}{note}"))
    return True


def _all_through(used, through: set, lit_by_world: bool, world_through: bool) -> bool:
    """Whether every shadow-casting light, and the world where it lights the hair,
    goes through the global shadows (and at least one does)."""
    casting = {n for n, li in enumerate(used) if li.shadow}
    return (casting <= through) and (world_through or not lit_by_world) and bool(casting or world_through)


def _scattering(used, lit_by_world: bool, look: Appearance, decisions: list) -> None:
    """The multiple scattering decision (hrir.dual_scattering), which the
    appearance's slice carries: only said here, so that the panel and the log
    tell what the shells shade with."""
    if not used and not lit_by_world:
        decisions.append(Decision("dual scattering", False, "no light is simulated"))
    elif look.scattering != "dual":
        decisions.append(Decision("dual scattering", False, "single scattering chosen"))
    else:
        share = dual_scattering.change(look.fibre_slice())
        runs = share >= dual_scattering.NEGLIGIBLE
        limit = f"{dual_scattering.NEGLIGIBLE:.0%}"
        why = (
            f"the strands' back-scatter between them adds {share:.1%} of their light"
            if runs
            else f"the strands' back-scatter between them adds {share:.2%} of their light, under {limit}"
        )
        decisions.append(Decision("dual scattering", runs, why))


def _self_shadow(used, lit_by_world: bool, look: Appearance, toggles: Toggles, decisions: list, own=False) -> bool:
    """Whether eq. 12's self-shadow map is made: a simulated light casts shadows
    (the world's light is shadowed by the layers as a casting lamp's is), and
    not every one of them has its clusters shade themselves in its global
    shadow (`own`: hrir.global_shadow's own section depth, which is eq. 12's
    job done for each light's direction)."""
    casting = [repr(li.name) for li in used if li.shadow]
    if lit_by_world:
        casting.append("the world's light")
    if not used and not lit_by_world:
        shadow, why = False, "no light is simulated"
    elif not toggles.shadows:
        shadow, why = False, "switched off"
    elif look.k_shadow == 0:
        shadow, why = False, "k_shadow is 0"
    elif not casting:
        shadow, why = False, "no simulated light casts shadows"
    elif own:
        shadow, why = False, "each cluster shades itself toward each light in its global shadow (the strands' radii)"
    else:
        shadow, why = True, f"cast by {', '.join(casting)}"
    decisions.append(Decision("self-shadow map", shadow, why))
    for light in used:
        if not light.shadow and shadow:
            decisions.append(Decision(f"shadow of '{light.name}'", False, "its shadows are off"))
    return shadow


def _global_shadows(used, look: Appearance, toggles: Toggles, eye, hair_centre, decisions: list) -> set:
    """The simulated lights (their numbers) whose global shadows are made."""
    through = set()
    for n, light in enumerate(used):
        if not (light.shadow and toggles.shadows and look.k_shadow > 0):
            continue
        is_behind = eye is not None and _behind(np.asarray(eye, np.float64), light, np.asarray(hair_centre, np.float64))
        if toggles.global_shadows == "on":
            on, why = True, "switched on"
        elif toggles.global_shadows == "off":
            on, why = False, "switched off"
        elif toggles.see_through:
            on, why = True, "the far side of each cluster shows through, in its near side's shadow"
        elif is_behind:
            on, why = True, "it lights the hair from behind"
        else:
            on, why = False, "it lights the hair from the front and only near sides show: eq. 12 suffices"
        if on:
            through.add(n)
        decisions.append(Decision(f"global shadow of '{light.name}'", on, why))
    return through


def _world_through(look: Appearance, toggles: Toggles, decisions: list) -> bool:
    """Whether the world's light goes through the global shadows (a world lights the hair)."""
    on = False
    if not (toggles.shadows and look.k_shadow > 0):
        why = "self-shadows are off" if not toggles.shadows else "k_shadow is 0"
    elif toggles.global_shadows == "off":
        why = "switched off"
    else:
        on, why = True, "light from every direction passes through the hair"
    decisions.append(Decision("global shadow of the world", on, why))
    return on


def _occluded(used, occluders: int, hair_centre, hair_radius, decisions: list) -> set:
    """The simulated lights (their numbers) that other objects' shadows are made for."""
    occluded = set()
    for n, light in enumerate(used):
        if not light.shadow:
            continue
        if not occluders:
            why = "no other object casts shadows"
        elif light.kind != "SUN" and float(np.linalg.norm(light.position - np.asarray(hair_centre))) <= hair_radius:
            why = "it is inside the hair's bounds (no single view from it)"
        else:
            occluded.add(n)
            why = f"{occluders} triangles of other objects may block it"
        decisions.append(Decision(f"shadows of other objects from '{light.name}'", n in occluded, why))
    return occluded


def _behind(eye: np.ndarray, light: Light, centre: np.ndarray) -> bool:
    """Whether the light is on the far side of the hair from the eye."""
    to_eye = eye - centre
    return float(to_eye @ light.to_light(centre[None])[0]) < 0.0
