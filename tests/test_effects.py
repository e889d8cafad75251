"""The effects planner: only what the scene calls for runs, each decision with a reason."""

import numpy as np

from hrir import effects
from hrir.scene import Light

CENTRE, RADIUS = np.zeros(3), 1.0


def decided(p, effect):
    (d,) = [d for d in p.decisions if d.effect == effect]
    return d


def test_no_light_means_no_lighting_and_no_shadow_map():
    p = effects.plan([], CENTRE, RADIUS)
    assert p.lights == [] and not p.shadow
    assert "no light" in decided(p, "lighting").reason


def test_a_light_with_shadows_off_casts_no_shadow_map():
    p = effects.plan([Light("SUN", shadow=False, name="Key")], CENTRE, RADIUS)
    assert not p.shadow and "casts shadows" in decided(p, "self-shadow map").reason
    both = effects.plan([Light("SUN", shadow=False, name="Key"), Light("SUN", name="Rim")], CENTRE, RADIUS)
    assert both.shadow and not decided(both, "shadow of 'Key'").runs


def test_static_scenes_make_maps_once():
    assert not effects.plan([Light("SUN")], CENTRE, RADIUS).per_frame
    moving = effects.plan([Light("SUN")], CENTRE, RADIUS, animated={"camera": True, "hair": False})
    assert moving.per_frame and "camera" in decided(moving, "maps every frame").reason


def test_lights_that_cannot_reach_the_hair_are_skipped():
    lights = [
        Light("SPOT", position=[0, 0, 10], direction=[0, 0, 1], spot_angle=0.3, name="Away"),
        Light("SPOT", position=[0, 0, 10], direction=[0, 0, -1], spot_angle=0.3, name="Down"),
        Light("AREA", position=[0, 0, 5], direction=[0, 0, 1], name="Behind"),
        Light("POINT", position=[0, 0, 50], cutoff=10.0, name="Far"),
        Light("POINT", position=[0, 0, 5], strength=0.0, name="Dark"),
        Light("POINT", position=[0, 0, 5], name="Near"),
    ]
    p = effects.plan(lights, CENTRE, RADIUS)
    assert [li.name for li in p.lights] == ["Down", "Near"]
    assert "cone" in decided(p, "light 'Away'").reason and "behind" in decided(p, "light 'Behind'").reason
    assert "custom distance" in decided(p, "light 'Far'").reason and "zero" in decided(p, "light 'Dark'").reason


def test_at_most_four_lights_the_strongest():
    lights = [Light("SUN", strength=float(k), name=f"L{k}") for k in range(1, 7)]
    p = effects.plan(lights, CENTRE, RADIUS)
    assert sorted(li.name for li in p.lights) == ["L3", "L4", "L5", "L6"]
    assert "strongest" in decided(p, "light 'L1'").reason


def test_toggles_and_the_report():
    p = effects.plan([Light("SUN")], CENTRE, RADIUS, toggles=effects.Toggles(shadows=False))
    assert not p.shadow and p.appearance.k_shadow == 0
    text = p.report()
    assert "self-shadow map: off (switched off)" in text
    off = effects.plan([Light("SUN")], CENTRE, RADIUS, toggles=effects.Toggles(lighting=False))
    assert off.lights == [] and not decided(off, "lighting").runs


def test_global_shadows_for_lights_behind_the_hair():
    front = Light("SUN", direction=[0.0, 1.0, 0.0], name="Front")  # travels +y: from the eye's side
    back = Light("SUN", direction=[0.0, -1.0, 0.0], name="Back")
    eye = [0.0, -10.0, 0.0]
    seen = effects.plan([front, back], CENTRE, RADIUS, eye=eye)  # far sides show: every casting light
    assert seen.through == frozenset({0, 1})
    assert "far side" in decided(seen, "global shadow of 'Front'").reason
    near_only = effects.Toggles(see_through=False)
    p = effects.plan([front, back], CENTRE, RADIUS, eye=eye, toggles=near_only)
    assert p.through == frozenset({1})
    assert "from behind" in decided(p, "global shadow of 'Back'").reason
    assert "front" in decided(p, "global shadow of 'Front'").reason
    on = effects.plan([front, back], CENTRE, RADIUS, eye=eye, toggles=effects.Toggles(global_shadows="on"))
    assert on.through == frozenset({0, 1})
    off = effects.plan([front, back], CENTRE, RADIUS, eye=eye, toggles=effects.Toggles(global_shadows="off"))
    assert off.through == frozenset()
    unshadowed = effects.plan([Light("SUN", direction=[0, -1, 0], shadow=False)], CENTRE, RADIUS, eye=eye)
    assert unshadowed.through == frozenset()


def test_the_world_is_planned_like_a_light():
    """A black world costs nothing; a lit one lights the hair and asks for the
    self-shadow map even with no lamp; lighting off drops it."""
    from hrir import world

    sky = world.from_colour((0.2, 0.3, 0.5))
    plan = effects.plan([], np.zeros(3), 1.0, world=world.BLACK)
    assert plan.world is None and "world light: off (the world is black)" in plan.report()
    plan = effects.plan([], np.zeros(3), 1.0, world=sky)
    assert plan.world is sky and plan.shadow
    assert "world light: on (radiance from the world's colour)" in plan.report()
    assert "self-shadow map: on (cast by the world's light)" in plan.report()
    plan = effects.plan([], np.zeros(3), 1.0, toggles=effects.Toggles(lighting=False), world=sky)
    assert plan.world is None and "world light: off (lighting is switched off)" in plan.report()
    plan = effects.plan([], np.zeros(3), 1.0, toggles=effects.Toggles(shadows=False), world=sky)
    assert plan.world is sky and not plan.shadow


def test_other_objects_shadows_are_planned_for_casting_lights_outside_the_hair():
    sun = Light("SUN", name="Key")
    lamp = Light("POINT", position=[0.2, 0.0, 0.0], name="Inside")
    quiet = Light("SUN", name="Fill", shadow=False)
    plan = effects.plan([sun, lamp, quiet], np.zeros(3), 1.0, occluders=120)
    assert plan.occluded == frozenset({0})
    assert "shadows of other objects from 'Key': on (120 triangles of other objects may block it)" in plan.report()
    assert "shadows of other objects from 'Inside': off (it is inside the hair's bounds" in plan.report()
    plan = effects.plan([sun], np.zeros(3), 1.0)
    assert plan.occluded == frozenset() and "off (no other object casts shadows)" in plan.report()


def test_with_the_strands_radii_each_cluster_shades_itself_in_its_global_shadows_and_eq_12_goes():
    """The strands' own depth (own_depth) puts each cluster back into its global
    shadows (hrir.global_shadow): eq. 12 is not made where every casting light and
    the world go through them, and is where one does not (global shadows off)."""
    from hrir import world

    key, eye = Light("SUN", direction=[0.0, 1.0, 0.0], name="Key"), [0.0, -10.0, 0.0]
    sky = world.from_colour((0.2, 0.3, 0.5))
    own = effects.plan([key], CENTRE, RADIUS, eye=eye, world=sky, own_depth=True)
    assert own.through == frozenset({0}) and own.world_through and not own.shadow
    assert "shades itself" in decided(own, "self-shadow map").reason
    assert effects.plan([key], CENTRE, RADIUS, eye=eye, world=sky).shadow  # without radii: eq. 12 as before
    off = effects.Toggles(global_shadows="off")
    assert effects.plan([key], CENTRE, RADIUS, eye=eye, toggles=off, own_depth=True).shadow
    front_only = effects.Toggles(see_through=False)  # a front light's global shadow is not made: eq. 12 stays
    assert effects.plan([key], CENTRE, RADIUS, eye=eye, toggles=front_only, own_depth=True).shadow
