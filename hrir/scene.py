"""Camera and lights as plain arrays: what the on-line phase needs of a scene,
filled from Blender by the operators or by hand in scripts and tests."""

from __future__ import annotations

import dataclasses

import numpy as np

from . import checks

LIGHT_KINDS = ("SUN", "POINT", "SPOT", "AREA")


def _point(name: str, v) -> np.ndarray:
    """Three finite numbers as a float64 vector, or a ValueError naming `name`."""
    try:
        v = np.asarray(v, np.float64).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be three numbers, not {v!r}") from None
    if not np.isfinite(v).all():
        raise ValueError(f"{name} {tuple(v)} is not finite")
    return v


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n == 0.0:
        raise ValueError(f"{tuple(v)} is not a usable direction")
    return v / n


@dataclasses.dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole (or orthographic) camera looking along `forward`, `up` on screen."""

    position: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    fov: float = np.radians(40.0)  # full vertical angle (perspective)
    width: int = 256
    height: int = 256
    ortho_scale: float | None = None  # full vertical extent when orthographic

    def __post_init__(self):
        f = _unit(self.forward)
        right = np.cross(f, np.asarray(self.up, np.float64))
        object.__setattr__(self, "forward", f)
        object.__setattr__(self, "up", np.cross(_unit(right), f))
        object.__setattr__(self, "position", _point("camera position", self.position))
        object.__setattr__(self, "width", checks.whole("camera width", self.width, 1, 1 << 16))
        object.__setattr__(self, "height", checks.whole("camera height", self.height, 1, 1 << 16))
        if self.ortho_scale is None:
            object.__setattr__(self, "fov", checks.real("camera fov", self.fov, 0.0, open_lo=True))
            if self.fov >= np.pi:
                raise ValueError(f"camera fov = {self.fov} must be below π")
        else:  # a zero extent divided every pixel coordinate by zero
            scale = checks.real("camera ortho_scale", self.ortho_scale, 0.0, open_lo=True)
            object.__setattr__(self, "ortho_scale", scale)

    @classmethod
    def look_at(cls, position, target, up=(0.0, 0.0, 1.0), **kwargs) -> Camera:
        return cls(np.asarray(position, float), np.asarray(target, float) - np.asarray(position, float), up, **kwargs)

    @property
    def right(self) -> np.ndarray:
        return np.cross(self.forward, self.up)

    def to_eye(self, points: np.ndarray) -> np.ndarray:
        """Unit vectors from points (... x 3) toward the eye (v of eq. 8–11)."""
        if self.ortho_scale is not None:
            return np.broadcast_to(-self.forward, np.shape(points)).copy()
        d = self.position - points
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)

    @property
    def pixels_per_unit(self) -> float:
        """Pixels per world unit: at depth 1 (perspective), or anywhere (orthographic)."""
        if self.ortho_scale is None:
            return 0.5 * self.height / np.tan(0.5 * self.fov)
        return self.height / self.ortho_scale

    def project(self, points: np.ndarray):
        """Pixel coordinates (x right, y up, origin bottom-left) and view depth of points."""
        d = points - self.position
        depth = d @ self.forward
        x, y = d @ self.right, d @ self.up
        scale = self.pixels_per_unit
        if self.ortho_scale is None:
            safe = np.where(depth > 1e-12, depth, 1e-12)
            x, y = x / safe * scale, y / safe * scale
        else:
            x, y = x * scale, y * scale
        return np.stack([x + 0.5 * self.width, y + 0.5 * self.height], axis=-1), depth


@dataclasses.dataclass(frozen=True, eq=False)
class Light:
    """A Blender-like light. `direction` is where a sun, spot or area light points."""

    kind: str
    position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    direction: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    colour: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(3))
    strength: float = 1.0  # relative; the shading is linear in it
    shadow: bool = True
    spot_angle: float = np.radians(45.0)  # full cone angle of a spot
    cutoff: float | None = None  # a custom distance beyond which the light stops
    name: str = "Light"

    def __post_init__(self):
        if self.kind not in LIGHT_KINDS:
            raise ValueError(f"light {self.name!r}: kind {self.kind!r} is not one of {LIGHT_KINDS}")
        object.__setattr__(self, "position", _point(f"light {self.name!r} position", self.position))
        object.__setattr__(self, "direction", _unit(self.direction))
        colour = _point(f"light {self.name!r} colour", self.colour)
        if (colour < 0).any():  # Blender allows negative lights; the shading would go negative
            raise ValueError(f"light {self.name!r}: colour {tuple(colour)} has a negative channel")
        object.__setattr__(self, "colour", colour)
        strength = checks.real(f"light {self.name!r} strength", self.strength)
        if strength < 0:
            raise ValueError(f"light {self.name!r}: strength {strength} is negative (not simulated)")
        object.__setattr__(self, "strength", strength)
        angle = checks.real(f"light {self.name!r} spot_angle", self.spot_angle, 0.0, np.pi)
        object.__setattr__(self, "spot_angle", angle)
        if self.cutoff is not None:
            object.__setattr__(self, "cutoff", checks.real(f"light {self.name!r} cutoff", self.cutoff, 0.0))

    def irradiance(self, points: np.ndarray) -> np.ndarray:
        """How strongly the light reaches each point (... x 3 -> ...): its strength
        for a sun; strength / (4π d²) for the others, zero outside a spot's cone
        (with a soft 5 % edge), behind an area light, or past the cutoff."""
        points = np.asarray(points, np.float64)
        if self.kind == "SUN":
            return np.full(points.shape[:-1], float(self.strength))
        d = points - self.position
        dist2 = np.maximum((d * d).sum(-1), 1e-30)
        out = self.strength / (4.0 * np.pi * dist2)
        cos = (d @ self.direction) / np.sqrt(dist2)
        if self.kind == "SPOT":
            edge = np.cos(0.5 * self.spot_angle)
            out = out * np.clip((cos - edge) / max(0.05 * (1.0 - edge), 1e-9), 0.0, 1.0)
        elif self.kind == "AREA":
            out = out * np.maximum(cos, 0.0)
        if self.cutoff is not None:
            out = np.where(dist2 <= self.cutoff**2, out, 0.0)
        return out

    def to_light(self, points: np.ndarray) -> np.ndarray:
        """Unit vectors from points (... x 3) toward the light (l of eq. 8–11), per point."""
        if self.kind == "SUN":
            return np.broadcast_to(-self.direction, np.shape(points)).copy()
        d = self.position - points
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
