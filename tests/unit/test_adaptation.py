"""Adaptation that follows the geometry (issue 15): where an object's surface points are as it
rests in the recess, each built-in class's Δ against hand-computed values for two sphere sizes
and a box, user class fields, and the --no-adapt control (exactly the taught keypoints)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachtool.errors import FileFormatError
from teachtool.interaction_classes import builtin_classes, load_classes, surface_point_words
from teachtool.object_geometry import (
    DEFAULT_REST, away_from_thumb, half_width_m, rest_centre_z, surface_point_delta,
)
from teachtool.template import Template, TemplateKeypoint, adapt
from teachtool.types import ObjectSpec

S50 = ObjectSpec.parse("sphere:50")
S60 = ObjectSpec.parse("sphere:60")
S70 = ObjectSpec.parse("sphere:70")
BOX = ObjectSpec.parse("box:50x40x50")

# Hand-computed (recess: plate top 8 mm, ring radius 8 mm, tube 2.5 mm):
# z_c = 0.008 + 0.0025 + sqrt((r + 0.0025)^2 - 0.008^2)
#   r = 0.030: sqrt(0.0325^2 - 0.008^2) = sqrt(0.00099225) = 0.0315 -> 0.042
#   r = 0.025: sqrt(0.0275^2 - 0.008^2) = sqrt(0.00069225) = 0.0263106442 -> 0.0368106442
#   r = 0.035: sqrt(0.0375^2 - 0.008^2) = sqrt(0.00134225) = 0.0366367302 -> 0.0471367302
# box 50 mm high on the capsule tops: 0.008 + 0.005 + 0.025 = 0.038
ZC = {50: 0.0368106442, 60: 0.042, 70: 0.0471367302}


def test_rest_height_of_spheres_and_flat_objects():
    for d, z in ZC.items():
        assert rest_centre_z(ObjectSpec.parse(f"sphere:{d}")) == pytest.approx(z, abs=1e-9)
    assert rest_centre_z(BOX) == pytest.approx(0.038, abs=1e-12)
    assert rest_centre_z(ObjectSpec.parse("cylinder:50x60")) == pytest.approx(0.043, abs=1e-12)
    # A sphere that fits through the ring (r + t <= 8 mm; 6 mm across) rests on the plate.
    assert rest_centre_z(ObjectSpec("sphere", (0.006,))) == pytest.approx(0.011, abs=1e-12)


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
    """Keypoints at the identity rotation (palm down, fingers +x), thumb along tool -x (the
    twin)."""
    kps = [TemplateKeypoint(i * 10, "test", c, c, "", np.array([-0.12, 0.0, 0.1 + 0.01 * i,
                                                                0, 0, 0]))
           for i, c in enumerate(classes)]
    return Template(len(classes) * 10, kps, thumb_axis=(-1.0, 0.0, 0.0))


@pytest.mark.parametrize("text,match,line", [
    ("[classes.grip]\nsurface_point = [1.0]\n", "surface_point must be a list of 2 numbers", 2),
    ("[classes.grip]\n\nsurface_point = \"top\"\n", "surface_point must be a list of 2", 3),
    ("[classes.grip]\nholds = 1\n", "holds must be true or false", 2),
    ("[classes.grip]\nflat_round_points = [[1.0, 1.0]]\n", "flat_round_points must be two", 2),
    ("[classes.grip]\ndescription = \"x\"\ncylinder_point = [0.8, 1.0]\n",
     "cylinder_point must be a list of 3 numbers", 3),
    ("[classes.grip]\ncylinder_pinch_below_m = -0.05\n",
     "cylinder_pinch_below_m is a diameter in metres, 0 or more", 2),
])
def test_bad_geometry_fields_name_the_line(tmp_path, text, match, line):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(FileFormatError, match=match) as e:
        load_classes(f)
    assert e.value.line == line and str(f) in str(e.value)


def test_user_class_with_a_surface_point_and_holds(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[classes.top_press]\nlike = "finger_contact"\nsurface_point = [0.0, 1.0]\n\n'
                 '[classes.hold_up]\nholds = true\nlift_gain = 1.0\n')
    cl = load_classes(f)
    assert cl["top_press"].offset_gain == (1.0, 1.0, 1.0)  # from finger_contact
    tpl = _twin_template(["free", "top_press", "hold_up", "free"])
    tpl.classes = cl
    d = adapt(tpl, S60, S50, lift_height_m=0.01) - tpl.poses
    top = ZC[50] - ZC[60] - 0.005  # the top comes down by the centre's drop and by dr
    np.testing.assert_allclose(d[1], [0, 0, top, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(d[2], [0, 0, top + 0.01, 0, 0, 0], atol=1e-9)  # holds it, lifts
    np.testing.assert_allclose(d[[0, 3]], 0, atol=1e-12)
    assert "top" in cl["top_press"].effect() and "grip" in cl["hold_up"].effect()


# Hand-computed Δ (m) of each built-in class, hand palm down (a = +x), thumb along tool -x:
# sphere 70 (dr = +5 mm, larger: the grasp classes follow (1.5, -2), one half height below the
#   object's bottom and 1.5 half widths away from the thumb: the hand goes forward by 1.5·dr
#   and down by the radius change relative to the centre):
#   Δx = 1.5 * 0.005 = +0.0075; Δz_c = 0.0471367302 - 0.042 = +0.0051367302;
#   Δz = Δz_c - 2 * 0.005 = -0.0048632698
# sphere 50 (dr = -5 mm, smaller: they follow (-2, -0.4), one half width beyond the flank
#   facing the thumb, 0.4 half heights below the centre): Δx = -2 * -0.005 = +0.010;
#   Δz_c = 0.0368106442 - 0.042 = -0.0051893558; Δz = Δz_c + -0.4 * -0.005 = -0.0031893558
# box 50x40x50 (flat-topped; half width along x 25 mm, 5 mm less; smaller):
#   every grasp class (thumb_contact too: the grasp keypoints move together) goes from the
#   sphere's top (0, 0.072) to the box's top edge away from the thumb (0.025, 0.038 + 0.025):
#   Δ = (+0.025, 0, -0.009)
# cylinder 50x50 (flat-topped, round top, under 52.5 mm across: cylinder_pinch_point
#   (0.8, -0.5, 1), b = z × a = +y):
#   (0.8 * 0.025, -0.5 * 0.025, 0.038 + 0.025) - (0, 0, 0.072) = (+0.020, -0.0125, -0.009)
# cylinder 60x50 (wider: cylinder_point (0.5, 0, 1)): (0.5 * 0.030, 0, 0.063) - (0, 0, 0.072)
#   = (+0.015, 0, -0.009)
FINGER_70 = [0.0075, 0.0, -0.0048632698]
THUMB_70 = [0.0075, 0.0, -0.0048632698]
FINGER_50 = [0.010, 0.0, -0.0031893558]
THUMB_50 = [0.010, 0.0, -0.0031893558]
FINGER_BOX = THUMB_BOX = [0.025, 0.0, -0.009]
CYL = ObjectSpec.parse("cylinder:50x50")
FINGER_CYL = THUMB_CYL = [0.020, -0.0125, -0.009]


@pytest.mark.parametrize("target,finger,thumb", [
    (S70, FINGER_70, THUMB_70), (S50, FINGER_50, THUMB_50), (BOX, FINGER_BOX, THUMB_BOX),
    (CYL, FINGER_CYL, THUMB_CYL),
])
def test_builtin_classes_against_hand_computed_values(target, finger, thumb):
    names = ["free", "approach", "finger_contact", "thumb_contact", "reorient", "lift",
             "carry", "release", "free"]
    tpl = _twin_template(names)
    lift = 0.02
    d = adapt(tpl, S60, target, lift_height_m=lift) - tpl.poses
    want = {"approach": finger, "finger_contact": finger, "thumb_contact": thumb,
            "reorient": finger}
    for j, n in enumerate(names):
        if n in want:
            np.testing.assert_allclose(d[j, :3], want[n], atol=1e-9, err_msg=n)
    # lift holds the grip of the keypoint before it (reorient) and rises by the lift height
    np.testing.assert_allclose(d[5, :3], np.asarray(finger) + [0, 0, lift], atol=1e-9)
    np.testing.assert_allclose(d[6, :3], [0, 0, lift], atol=1e-12)  # carry: a fixed place
    np.testing.assert_allclose(d[[0, 7, 8]], 0.0, atol=1e-12)
    np.testing.assert_allclose(d[:, 3:], 0.0, atol=1e-12)  # no class turns the hand
    # The taught object: nothing moves.
    np.testing.assert_allclose(adapt(tpl, S60, S60), tpl.poses, atol=1e-12)


def test_cylinder_points_replace_the_top_edge_on_an_upright_cylinder(tmp_path):
    """On an upright cylinder the cylinder's own point replaces the top edge, and below
    cylinder_pinch_below_m across the pinch point (its sideways part along b = ẑ × a), not on
    a box; a class naming its own surface point drops both, as it drops flat_round_points; the
    words say which way the pinch moves."""
    tpl = _twin_template(["free", "finger_contact", "free"])
    d_cyl = adapt(tpl, S60, CYL) - tpl.poses
    np.testing.assert_allclose(d_cyl[1, :3], FINGER_CYL, atol=1e-9)
    wide = adapt(tpl, S60, ObjectSpec.parse("cylinder:60x50")) - tpl.poses
    np.testing.assert_allclose(wide[1, :3], [0.015, 0.0, -0.009], atol=1e-9)
    c = builtin_classes()["finger_contact"]
    assert c.cylinder_pinch_below_m == pytest.approx(0.0525)
    assert c.flat_point_for(ObjectSpec.parse("cylinder:52x50")) == c.cylinder_pinch_point
    assert c.flat_point_for(ObjectSpec.parse("cylinder:53x50")) == c.cylinder_point
    assert c.flat_point_for(BOX) == c.flat_round_points[0]
    # Turned a quarter about z (fingertips along +y), across the hand is -x.
    turned = _twin_template(["free", "finger_contact", "free"])
    for kp in turned.keypoints:
        kp.pose[3:] = [0.0, 0.0, math.pi / 2]
    d_t = adapt(turned, S60, CYL) - turned.poses
    np.testing.assert_allclose(d_t[1, :3], [0.0125, 0.020, -0.009], atol=1e-9)
    # A cylinder taught, a sphere as the target: the move back.
    tpl_c = _twin_template(["free", "finger_contact", "free"])
    np.testing.assert_allclose((adapt(tpl_c, CYL, S60) - tpl_c.poses)[1, :3],
                               -np.asarray(FINGER_CYL), atol=1e-9)
    f = tmp_path / "c.toml"
    f.write_text('[classes.own]\nlike = "finger_contact"\nsurface_point = [0.0, 1.0]\n')
    own = load_classes(f)["own"]
    assert own.cylinder_point is None and own.cylinder_pinch_point is None
    words = builtin_classes()["finger_contact"].effect()
    assert "upright cylinder" in words and "under 52.5 mm across" in words
    assert "towards the middle finger" in words
    f.write_text('[classes.p]\ncylinder_pinch_below_m = "wide"\n')
    with pytest.raises(FileFormatError, match="cylinder_pinch_below_m must be a number"):
        load_classes(f)


def test_suggestion_reasons_say_what_the_class_follows():
    from teachtool.class_suggestions import suggest_classes
    from teachtool.keypoints import propose_keypoints
    from teachtool.synthetic_demo import synthetic_demo

    d = synthetic_demo(200, seed=3)
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=7)
    sug = suggest_classes(d.t_s, d.pose, pr.indices, pr.activity, pr.motion)
    cl = builtin_classes()
    for c, why in sug:
        assert why.endswith("adapts: " + cl[c].effect()), (c, why)
    assert any("flank" in why for c, why in sug if c in ("approach", "finger_contact",
                                                           "thumb_contact"))


@pytest.mark.parametrize("point,words", [
    ((1.5, -2.0), "the point 1 half height below the object's bottom, 1.5 half widths away from "
                  "the thumb (1.5, -2)"),
    ((0.0, -2.0), "the point 1 half height below the object's bottom (0, -2)"),
    ((-2.0, -0.4), "the point 1 half width beyond the object's flank facing the thumb, 0.4 half "
                   "heights below its centre (-2, -0.4)"),
    ((-1.5, 0.0), "the point 0.5 half widths beyond the object's flank facing the thumb (-1.5, 0)"),
    ((0.0, 1.0), "the object's top (0, 1)"),
])
def test_calibrated_points_off_the_surface_are_named_as_such(point, words):
    # The built-in rules' points lie below or beside the object, not on it: an angle "from the
    # top" would misname them (the class's effect, and every suggestion reason, quote these).
    assert surface_point_words(point) == words
