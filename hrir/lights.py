"""The light model, in one place (issue 12 §3): Blender's lamp kinds, their units,
falloff, spot cone and blend, area size and facing, and reach. The numpy
compositor, the exact reference, the maps and the planner read it here;
native/src/frame.c (`light_at`) and the node material (operators/adapters/material.py,
`_light_vector`) repeat the same formulas, and tests/test_lights.py holds the
three together per kind (and the rendered material in tests/test_render.py).

Blender's units (Cycles' light evaluation):
- SUN: strength is irradiance, W/m², from one direction.
- POINT: power P (W) radiated evenly, E = P / (4π d²). Its radius softens
  shadows only: a sphere of radius r < d gives the same irradiance.
- SPOT: a point lamp masked by its cone: × smoothstep((cos θ − cos ½α) /
  ((1 − cos ½α) · blend)), θ off its axis, α its spot size; blend 0 is a hard edge.
- AREA: a one-sided Lambertian emitter, radiance P / (π A): E = P cos θ_e /
  (π (d² + A/π)), θ_e the angle from its normal, which is exact on the axis of
  a disk and the point form far away (A from its shape and size).
- A sun's angle softens shadows only.
- A custom distance (cutoff) ends the light there.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import checks

LIGHT_KINDS = ("SUN", "POINT", "SPOT", "AREA")  # the order of native SATF_LIGHT_*
AREA_SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")
PACKED = 16  # floats a light takes in the native frame's table (`packed`)


def area_of(shape: str, size: float, size_y: float | None = None) -> float:
    """An area lamp's emitting area (m²) from Blender's shape and sizes."""
    if shape not in AREA_SHAPES:
        raise ValueError(f"area shape {shape!r} is not one of {AREA_SHAPES}")
    size_y = size if size_y is None or shape in ("SQUARE", "DISK") else size_y
    area = size * size_y
    return area * np.pi / 4.0 if shape in ("DISK", "ELLIPSE") else area


@dataclasses.dataclass(frozen=True, eq=False)
class Light:
    """A Blender lamp. `direction` is where a sun, spot or area lamp points."""

    kind: str
    position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    direction: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    colour: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(3))
    strength: float = 1.0  # W/m² for a sun, W for the others (Blender's energy)
    shadow: bool = True
    spot_angle: float = np.radians(45.0)  # full cone angle of a spot (Blender's spot_size)
    cutoff: float | None = None  # a custom distance beyond which the light stops
    name: str = "Light"
    spot_blend: float = 0.15  # Blender's spot_blend: the cone's soft edge, a share of its cosine range
    area: float = 0.0  # an area lamp's emitting area, m² (0: a point-like emitter)
    radius: float = 0.0  # a point or spot lamp's radius, or a sun's angle: shadow softness only

    def __post_init__(self):
        if self.kind not in LIGHT_KINDS:
            raise ValueError(f"light {self.name!r}: kind {self.kind!r} is not one of {LIGHT_KINDS}")
        object.__setattr__(self, "position", checks.vector3(f"light {self.name!r} position", self.position))
        object.__setattr__(self, "direction", checks.unit(self.direction))
        colour = checks.vector3(f"light {self.name!r} colour", self.colour)
        if (colour < 0).any():  # Blender allows negative lights; the shading would go negative
            raise ValueError(f"light {self.name!r}: colour {tuple(colour)} has a negative channel")
        object.__setattr__(self, "colour", colour)
        strength = checks.real(f"light {self.name!r} strength", self.strength)
        if strength < 0:
            raise ValueError(f"light {self.name!r}: strength {strength} is negative (not simulated)")
        object.__setattr__(self, "strength", strength)
        # Blender stores 180° as float32 π, a hair above float64 π: within 1e-6 it is π
        angle = checks.real(f"light {self.name!r} spot_angle", self.spot_angle, 0.0, np.pi + 1e-6)
        object.__setattr__(self, "spot_angle", min(angle, np.pi))
        object.__setattr__(
            self, "spot_blend", checks.real(f"light {self.name!r} spot_blend", self.spot_blend, 0.0, 1.0)
        )
        object.__setattr__(self, "area", checks.real(f"light {self.name!r} area", self.area, 0.0))
        object.__setattr__(self, "radius", checks.real(f"light {self.name!r} radius", self.radius, 0.0))
        if self.cutoff is not None:
            object.__setattr__(self, "cutoff", checks.real(f"light {self.name!r} cutoff", self.cutoff, 0.0))

    @property
    def code(self) -> int:
        return LIGHT_KINDS.index(self.kind)

    @property
    def cone_cos(self) -> float:
        """cos of half the spot's cone angle."""
        return float(np.cos(0.5 * self.spot_angle))

    def irradiance(self, points: np.ndarray) -> np.ndarray:
        """How strongly the lamp reaches each point (... x 3 -> ...), in Blender's
        units (see the module): E of a sun, a point, a spot in its cone, an area
        lamp's facing side; zero past the cutoff."""
        points = np.asarray(points, np.float64)
        if self.kind == "SUN":
            return np.full(points.shape[:-1], float(self.strength))
        d = points - self.position
        dist2 = np.maximum((d * d).sum(-1), 1e-30)
        cos = (d @ self.direction) / np.sqrt(dist2)
        if self.kind == "AREA":
            out = self.strength * np.maximum(cos, 0.0) / (np.pi * (dist2 + self.area / np.pi))
        else:
            out = self.strength / (4.0 * np.pi * dist2)
        if self.kind == "SPOT":
            out = out * spot_mask(cos, self.cone_cos, self.spot_blend)
        if self.cutoff is not None:
            out = np.where(dist2 <= self.cutoff**2, out, 0.0)
        return out

    def to_light(self, points: np.ndarray) -> np.ndarray:
        """Unit vectors from points (... x 3) toward the lamp (l of eq. 8–11), per point."""
        if self.kind == "SUN":
            return np.broadcast_to(-self.direction, np.shape(points)).copy()
        d = self.position - points
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)

    def packed(self) -> list[float]:
        """The lamp as the native frame's row of PACKED floats (its order is the binding's)."""
        return [
            self.code,
            float(self.shadow),
            *self.position,
            *self.direction,
            *self.colour,
            self.strength,
            self.cone_cos,
            -1.0 if self.cutoff is None else self.cutoff,
            (1.0 - self.cone_cos) * self.spot_blend,
            self.area,
        ]


def spot_mask(cos, cone_cos: float, blend: float):
    """Cycles' spot attenuation: smoothstep over the blend's share of the cosine range."""
    smooth = (1.0 - cone_cos) * blend
    t = np.clip((np.asarray(cos, np.float64) - cone_cos) / max(smooth, 1e-9), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)
