"""Absurd or mistyped settings at the hrir entry points: a ValueError naming the
argument, never a numpy TypeError, a ZeroDivisionError or a silent NaN."""

import numpy as np
import pytest

from hrir import cluster, synthetic
from hrir.scene import Camera, Light


@pytest.fixture(scope="module")
def groom():
    return synthetic.scalp_groom(60, 8, seed=2)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"clusters": 4.0}, "clusters"),
        ({"clusters": 0}, "clusters"),
        ({"clusters": "4"}, "clusters"),
        ({"strands_per_cluster": 2.5}, "strands_per_cluster"),
        ({"strands_per_cluster": True}, "strands_per_cluster"),
        ({"shape_weight": float("nan")}, "shape_weight"),
        ({"shape_weight": -1.0}, "shape_weight"),
        ({"seed": -1}, "seed"),
        ({"macro_tolerance": float("inf")}, "macro_tolerance"),
    ],
)
def test_cluster_settings_are_refused_by_name(groom, kwargs, name):
    with pytest.raises(ValueError, match=name):
        cluster.build(groom, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"ortho_scale": 0.0}, "ortho_scale"),
        ({"ortho_scale": float("nan")}, "ortho_scale"),
        ({"width": 64.0}, "width"),
        ({"height": 0}, "height"),
        ({"fov": 0.0}, "fov"),
        ({"fov": float("nan")}, "fov"),
        ({"fov": 4.0}, "fov"),
    ],
)
def test_camera_settings_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        Camera.look_at([0, -5, 0], [0, 0, 0], **kwargs)


def test_camera_position_must_be_finite():
    with pytest.raises(ValueError, match="camera position"):
        Camera([np.nan, 0, 0], [0, 1, 0], [0, 0, 1])


@pytest.mark.parametrize(
    ("kwargs", "what"),
    [
        ({"strength": -2.0}, "strength -2.0 is negative"),
        ({"strength": float("nan")}, "strength"),
        ({"colour": (1.0, -0.5, 1.0)}, "negative channel"),
        ({"colour": (1.0, np.inf, 1.0)}, "colour"),
        ({"position": (0, 0)}, "position must be three numbers"),
        ({"spot_angle": -0.1}, "spot_angle"),
        ({"cutoff": -1.0}, "cutoff"),
    ],
)
def test_light_settings_are_refused_by_name(kwargs, what):
    with pytest.raises(ValueError, match=f"light 'Key'.*{what}"):
        Light("SPOT", name="Key", **kwargs)


def test_a_whole_float_setting_says_to_use_an_int(groom):
    with pytest.raises(ValueError, match=r"must be a whole number \(an int, not a float\)"):
        cluster.build(groom, clusters=3.0)
    assert cluster.build(groom, clusters=np.int64(3)).count == 3  # numpy integers are whole numbers
