"""Adaptation that follows the geometry (issue 15): where an object's surface points are as it
rests in the recess, each built-in class's Δ against hand-computed values for two sphere sizes
and a box, user class fields, and the --no-adapt control (exactly the taught keypoints)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachtool.errors import FileFormatError
from teachtool.interaction_classes import builtin_classes, load_classes
from teachtool.object_geometry import (
    DEFAULT_REST, away_from_thumb, half_width_m, rest_centre_z, surface_point_delta,
)
from teachtool.template import Template, TemplateKeypoint, adapt
from teachtool.types import ObjectSpec

S50 = ObjectSpec.parse("sphere:50")
S60 = ObjectSpec.parse("sphere:60")
S70 = ObjectSpec.parse("sphere:70")
BOX = ObjectSpec.parse("box:50x40x50")

# Hand-computed (recess: plate top 8 mm, ring radius 6 mm, tube 2.5 mm):
# z_c = 0.008 + 0.0025 + sqrt((r + 0.0025)^2 - 0.006^2)
#   r = 0.030: sqrt(0.0325^2 - 0.006^2) = sqrt(0.00102025) = 0.0319413525 -> 0.0424413525
#   r = 0.025: sqrt(0.0275^2 - 0.006^2) = sqrt(0.00072025) = 0.0268374738 -> 0.0373374738
#   r = 0.035: sqrt(0.0375^2 - 0.006^2) = sqrt(0.00137025) = 0.0370168880 -> 0.0475168880
# box 50 mm high on the capsule tops: 0.008 + 0.005 + 0.025 = 0.038
ZC = {50: 0.0373374738, 60: 0.0424413525, 70: 0.0475168880}


def test_rest_height_of_spheres_and_flat_objects():
    for d, z in ZC.items():
        assert rest_centre_z(ObjectSpec.parse(f"sphere:{d}")) == pytest.approx(z, abs=1e-9)
    assert rest_centre_z(BOX) == pytest.approx(0.038, abs=1e-12)
    assert rest_centre_z(ObjectSpec.parse("cylinder:50x60")) == pytest.approx(0.043, abs=1e-12)
    # A sphere that fits through the ring rests on the plate.
    assert rest_centre_z(ObjectSpec.parse("sphere:6")) == pytest.approx(0.011, abs=1e-12)


def test_rest_geometry_is_the_twin_scene():
    from teachtool.rig.twin.scene import DEFAULT_SCENE, object_rest_z

    assert DEFAULT_REST.plate_top_m == DEFAULT_SCENE.plate_top_m
    assert DEFAULT_REST.ring_radius_m == DEFAULT_SCENE.recess_ring_radius_m
    assert DEFAULT_REST.tube_radius_m == DEFAULT_SCENE.recess_tube_radius_m
    for spec in ("sphere:40", "sphere:75", "box:50x50x50", "cylinder:50x60"):
        o = ObjectSpec.parse(spec)
        assert rest_centre_z(o) == pytest.approx(object_rest_z(o), abs=1e-12)


def test_surface_points_move_with_the_size():
    a = np.array([1.0, 0.0, 0.0])
    top = surface_point_delta(S60, S50, (0.0, 1.0), a)
    np.testing.assert_allclose(top, [0, 0, ZC[50] - ZC[60] - 0.005], atol=1e-9)
    flank = surface_point_delta(S60, S70, (-1.0, 0.0), a)
    np.testing.assert_allclose(flank, [-0.005, 0, ZC[70] - ZC[60]], atol=1e-9)
    # A box's half width along a diagonal is its support function.
    d = np.array([math.sqrt(0.5), math.sqrt(0.5), 0.0])
    assert half_width_m(BOX, d) == pytest.approx(math.sqrt(0.5) * (0.025 + 0.020))
    # The direction away from the thumb turns with the hand (thumb along tool -x).
    np.testing.assert_allclose(away_from_thumb([0, 0, math.pi / 2], (-1, 0, 0)), [0, 1, 0],
                               atol=1e-12)
    np.testing.assert_allclose(away_from_thumb([0, 0, 0], (0, 0, 1)), [0, 0, 0])


def _twin_template(classes):
    """Keypoints at the identity rotation (palm down, fingers +x), thumb along tool -x (the twin)."""
    kps = [TemplateKeypoint(i * 10, "test", c, c, "", np.array([-0.12, 0.0, 0.1 + 0.01 * i,
                                                                0, 0, 0]))
           for i, c in enumerate(classes)]
    return Template(len(classes) * 10, kps, thumb_axis=(-1.0, 0.0, 0.0))
