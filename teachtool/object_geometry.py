"""Where an object's surfaces are when it rests on the plate, and how they move when the object's
size changes: the geometry the interaction classes follow (``interaction_classes``, T = R + Δ).

Frames and units: the base frame (z up, m), the object resting centred in the plate's recess at
x = y = 0. The recess is a ring of capsules lying on the plate (``RestGeometry``): ring radius ρ
(capsule centre line, m), tube radius t (m), plate top at height z_p (m).

- A sphere of radius r rests on the ring: its centre is at
  z_c(r) = z_p + t + sqrt((r + t)² − ρ²)  (m), its top at z_c + r.
  (The sphere touches every capsule where the distance from its centre to the capsule's centre
  line is r + t; the centre line is a circle of radius ρ at height z_p + t.)
- A box or an upright cylinder of height h stands on the capsules' tops:
  z_c = z_p + 2t + h / 2.

A *surface point* of an object is given in its half extents from its centre: (s_a, s_z) means
the point c + s_a·w·a + s_z·h2·ẑ, where a is the horizontal direction from the thumb towards the
fingertips (base frame, unit), w the object's half extent along a (sphere and cylinder: the
radius; box: the support function |a_x|·W/2 + |a_y|·D/2) and h2 its half height. A point with
a sideways part, (s_a, s_b, s_z), is c + s_a·w·a + s_b·w_b·b + s_z·h2·ẑ, with b = ẑ × a the
horizontal direction across the hand (on the twin's hand, palm down with the fingertips along
+x, b = +y: the index finger's side) and w_b the half extent along b. For a sphere
the point at polar angle θ from its top, towards a, is (sin θ, cos θ): (0, 1) is the top,
(−1, 0) the flank facing the thumb at the centre's height. When the object changes, that point
moves by

  Δp = Δz_c·ẑ + s_a·Δw·a + s_z·Δh2·ẑ   (m),

which is what a keypoint that keeps its pose relative to that point must move by.

Core module: numpy only. The twin's scene (``rig/twin/scene.py``) builds the same recess from its
``SceneParams``; a test checks that ``DEFAULT_REST`` matches it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teachtool.types import ObjectSpec


@dataclass(frozen=True)
class RestGeometry:
    """The support the object rests on: plate top height, recess ring radius and tube radius
    (m). Defaults: the twin's scene (8 mm plate, 8 mm ring of 2.5 mm capsules), which is also
    the lab's recessed plate as the twin models it."""

    plate_top_m: float = 0.008
    ring_radius_m: float = 0.008
    tube_radius_m: float = 0.0025


DEFAULT_REST = RestGeometry()


def rest_centre_z(obj: ObjectSpec, rest: RestGeometry = DEFAULT_REST) -> float:
    """Height (m) of the object's centre when it rests in the recess (see the module docstring).
    A sphere too small to sit on the ring (r + t ≤ ρ) would fall through it; it is taken to rest
    on the plate (z_c = z_p + r)."""
    t, rho = rest.tube_radius_m, rest.ring_radius_m
    if obj.shape == "sphere":
        r = obj.radius_m
        if r + t <= rho:
            return rest.plate_top_m + r
        return rest.plate_top_m + t + math.sqrt((r + t) ** 2 - rho ** 2)
    return rest.plate_top_m + 2 * t + obj.height_m / 2


def half_width_m(obj: ObjectSpec, direction) -> float:
    """The object's half extent (m) along the horizontal unit ``direction`` (base frame)."""
    a = np.asarray(direction, dtype=float)[:2]
    if obj.shape == "box":
        w, d = obj.size_m[0], obj.size_m[1]
        return float(abs(a[0]) * w / 2 + abs(a[1]) * d / 2)
    return float(obj.radius_m)


def half_height_m(obj: ObjectSpec) -> float:
    """Half the object's height (m): the radius for a sphere."""
    return float(obj.height_m / 2)


def away_from_thumb(rotvec, thumb_axis) -> np.ndarray:
    """The horizontal unit direction (base frame) from the thumb towards the fingertips for a
    hand at tool rotation ``rotvec`` (rad) with ``thumb_axis`` (tool frame, unit): −R·thumb_axis
    with its vertical part removed. A thumb axis pointing straight up or down has no horizontal
    direction: zero is returned (no horizontal move)."""
    from scipy.spatial.transform import Rotation

    v = -Rotation.from_rotvec(np.asarray(rotvec, dtype=float)).apply(
        np.asarray(thumb_axis, dtype=float))
    v[2] = 0.0
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-6 else np.zeros(3)


def across_hand(direction) -> np.ndarray:
    """b = ẑ × a: the horizontal unit direction across the hand for ``direction`` a (zero when
    a is)."""
    a = np.asarray(direction, dtype=float)
    return np.array([-a[1], a[0], 0.0])


def surface_point_m(obj: ObjectSpec, point, direction,
                    rest: RestGeometry = DEFAULT_REST) -> np.ndarray:
    """Base-frame position (m) of the surface point ``point`` = (s_a, s_z) or (s_a, s_b, s_z)
    (half extents) of ``obj`` resting centred in the recess, ``direction`` the unit vector a."""
    a = np.asarray(direction, dtype=float)
    if len(point) == 3:
        s_a, s_b, s_z = (float(v) for v in point)
    else:
        (s_a, s_z), s_b = (float(v) for v in point), 0.0
    c = np.array([0.0, 0.0, rest_centre_z(obj, rest)])
    p = c + s_a * half_width_m(obj, a) * a + np.array([0.0, 0.0, s_z * half_height_m(obj)])
    if s_b:
        b = across_hand(a)
        p = p + s_b * half_width_m(obj, b) * b
    return p


def is_flat_topped(obj: ObjectSpec) -> bool:
    """A box or an upright cylinder: a flat top with edges (a sphere is round)."""
    return obj.shape in ("box", "cylinder")


def surface_point_delta(taught: ObjectSpec, target: ObjectSpec, point, direction,
                        rest: RestGeometry = DEFAULT_REST) -> np.ndarray:
    """Δp (3,) (m, base frame): how far the surface point ``point`` moves from ``taught`` to
    ``target`` (both resting centred in the recess)."""
    return (surface_point_m(target, point, direction, rest)
            - surface_point_m(taught, point, direction, rest))
