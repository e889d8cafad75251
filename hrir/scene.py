"""Camera and lights as plain arrays: what the on-line phase needs of a scene,
filled from Blender by the operators or by hand in scripts and tests. The light
model itself (kinds, units, falloff, cone, area, reach) lives in hrir/lights.py;
Light is re-exported here, where scripts have always found it."""

from __future__ import annotations

import dataclasses

import numpy as np

from . import checks
from .lights import LIGHT_KINDS, Light  # noqa: F401 (re-exported)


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
        f = checks.unit(self.forward)
        right = np.cross(f, np.asarray(self.up, np.float64))
        object.__setattr__(self, "forward", f)
        object.__setattr__(self, "up", np.cross(checks.unit(right), f))
        object.__setattr__(self, "position", checks.vector3("camera position", self.position))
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

    def sees_spheres(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Whether any of each sphere (N x 3 centres, N radii) can be in the picture:
        inside every side plane of the view frustum by at most its radius, and not
        wholly behind the camera (conservative: a sphere the frustum's corner
        misses can still read as seen; never the other way)."""
        d = np.asarray(centres, np.float64) - self.position
        x, y, z = d @ self.right, d @ self.up, d @ self.forward
        r = np.asarray(radii, np.float64)
        aspect = self.width / self.height
        if self.ortho_scale is not None:
            half_y = 0.5 * self.ortho_scale
            return (np.abs(x) <= half_y * aspect + r) & (np.abs(y) <= half_y + r) & (z >= -r)
        tan_y = np.tan(0.5 * self.fov)
        tan_x = tan_y * aspect
        seen = z >= -r
        for side, tan in ((x, tan_x), (-x, tan_x), (y, tan_y), (-y, tan_y)):
            seen &= (side + tan * z) / np.sqrt(1.0 + tan * tan) >= -r
        return seen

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
