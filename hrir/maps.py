"""The maps an update makes (hrir.satf.MapBuilder) and the two images they live
in for Blender: the one home of the images' channel layout, which the native
update (native/src/update.c), the numpy path and the node material
(operators/adapters/material.py) all read."""

from __future__ import annotations

import dataclasses

import numpy as np

from .effects import MAX_LIGHTS as MAX_SIMULATED_LIGHTS


@dataclasses.dataclass(eq=False)
class Maps:
    """Atlases over every shell layer (H x W float32, row 0 at the bottom, as
    Blender images and UV v = 0 are)."""

    alpha: np.ndarray  # α of eq. 13–14, seen from the camera
    reflectance: list[np.ndarray]  # re per light (e / α of the records), in the order of `lights`
    shadow: np.ndarray | None  # eq. 12 from the α atlas; None when no light casts shadows
    lights: list[str]
    uniform: float  # fraction of HSVs that passed eq. 6
    lookups: int  # records looked up in all
    seconds: dict  # per stage
    world: np.ndarray | None = None  # the world's light reaching each texel (its shadows x the records' mean)
    backend: str = "numpy"  # which made them: "native" or "numpy" (MapBuilder.backend)
    images: Images | None = None  # the RGBA images whose channels these arrays are (views), if any
    skipped: int = 0  # clusters out of view whose texels were kept as they were (update's cull)
    levels: tuple | None = None  # clusters at each level of detail of their records (update's lod), or None
    # uint8 C: each cluster's level whose rows its maps fill, the mesh to show (lod), or None: every one at 0
    cluster_levels: np.ndarray | None = None
    culled: np.ndarray | None = None  # bool C: the clusters whose texels were kept (cull), or None
    hidden: int = 0  # sections of clusters in view it cannot see: behind hair or out of frame (cull; hrir.hidden)


IMAGE_LIGHTS = MAX_SIMULATED_LIGHTS  # light slots the two images hold: the lights the planner simulates
IMAGE_LAYOUT = 2  # the images' layout version (materials made for another are remade)


@dataclasses.dataclass(eq=False)
class Images:
    """The two RGBA float images the Blender material samples (operators/adapters/material.py),
    as one buffer each, height x width x 4 with row 0 at the bottom: `opacity`
    holds α (R), the self-shadow (G; 1 without one), the world's light reaching
    the texel (B; 1 without a world) and light slot 0's reflectance (A);
    `reflectance` slots 1..3 (R, G, B), needed only with two lights or more.
    The native update writes the maps straight into these channels, so an
    upload is one copy an image, and one image for one light."""

    opacity: np.ndarray
    reflectance: np.ndarray | None = None  # made when a second light first needs it
    written: tuple = (0, False, False)  # (lights, shadow, world) the last update wrote

    @classmethod
    def new(cls, height: int, width: int) -> Images:
        opacity = np.zeros((height, width, 4), np.float32)
        opacity[..., 1:3] = 1.0
        return cls(opacity)

    def channel(self, slot: int) -> tuple[np.ndarray, int]:
        """(buffer, channel) of a light slot's reflectance."""
        if not 0 <= slot < IMAGE_LIGHTS:
            raise ValueError(f"light slot {slot}: the images hold {IMAGE_LIGHTS}")
        if slot == 0:
            return self.opacity, 3
        if self.reflectance is None:
            self.reflectance = np.zeros(self.opacity.shape, np.float32)
        return self.reflectance, slot - 1

    def ready_for(self, lights: int, shadow: bool, world: bool) -> None:
        """Channels the last update wrote and this one will not go back to their
        defaults (0 reflectance, 1 shadow and world light)."""
        was_lights, was_shadow, was_world = self.written
        for slot in range(lights, was_lights):
            buffer, c = self.channel(slot)
            buffer[..., c] = 0.0
        if was_shadow and not shadow:
            self.opacity[..., 1] = 1.0
        if was_world != world:  # the atlas padding as the maps' own: 0 with a world
            self.opacity[..., 2] = 0.0 if world else 1.0
        self.written = (lights, shadow, world)

    def hold(self, maps: Maps) -> None:
        """Maps made in arrays of their own (the numpy backend) into these
        channels, as the native update writes them (at most IMAGE_LIGHTS lights)."""
        self.ready_for(min(len(maps.reflectance), IMAGE_LIGHTS), maps.shadow is not None, maps.world is not None)
        for slot, re in enumerate(maps.reflectance[:IMAGE_LIGHTS]):
            buffer, channel = self.channel(slot)
            buffer[..., channel] = re
        self.opacity[..., 0] = maps.alpha
        if maps.shadow is not None:
            self.opacity[..., 1] = maps.shadow
        if maps.world is not None:
            self.opacity[..., 2] = maps.world  # the world's light reaching the texel
