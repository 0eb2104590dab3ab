"""Interaction classes (built-in and from TOML), adaptation T = R + Δ, class suggestions, the
template storage dict and the replay trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teachtool.class_suggestions import suggest_classes
from teachtool.errors import FileFormatError, UserError
from teachtool.keypoints import Keypoint, propose_keypoints
from teachtool.replay import replay_trajectory
from teachtool.synthetic_demo import synthetic_demo
from teachtool.template import (
    DEFAULT_THUMB_AXIS, SCHEMA_VERSION, Template, TemplateKeypoint, adapt, builtin_classes,
    load_classes, make_template, resolve_class, template_from_dict, template_to_dict,
)
from teachtool.types import ObjectSpec, Perturbation

S60 = ObjectSpec.parse("sphere:60")
S70 = ObjectSpec.parse("sphere:70")
S50 = ObjectSpec.parse("sphere:50")

BUILTINS = ("approach", "finger_contact", "thumb_contact", "reorient", "lift", "carry",
            "release", "free")


def _template(classes_per_kp, rotvecs=None, thumb_axis=DEFAULT_THUMB_AXIS, n=None):
    k = len(classes_per_kp)
    n = n or (k * 10)
    idx = np.linspace(0, n - 1, k).astype(int)
    kps = []
    for j, (i, c) in enumerate(zip(idx, classes_per_kp)):
        rv = rotvecs[j] if rotvecs is not None else [math.pi - 0.1, 0.0, 0.0]
        pose = np.array([0.1 * j, -0.4, 0.2, *rv])
        kps.append(TemplateKeypoint(int(i), "test", c, c, "", pose))
    return Template(n, kps, thumb_axis=thumb_axis)


# --------------------------------------------------------------------------- classes


def test_builtin_classes_are_documented():
    cl = builtin_classes()
    assert set(BUILTINS) <= set(cl)
    for name in BUILTINS:
        assert cl[name].description and cl[name].effect()
    assert resolve_class("none", cl).name == "free"
    assert resolve_class("Thumb_Contact", cl).name == "thumb_contact"
    with pytest.raises(UserError,
                       match="unknown interaction class 'grab'.*approach.*thumb_contact"):
        resolve_class("grab", cl)


def _old_style_classes():
    """Classes written with the per-dr coefficients (as user class files may be)."""
    from teachtool.interaction_classes import InteractionClass

    cl = builtin_classes()
    cl["toward_thumb"] = InteractionClass("toward_thumb", offset_gain=(1.0, 1.0, 1.0),
                                          dr_thumb=1.0)
    cl["away_thumb"] = InteractionClass("away_thumb", offset_gain=(1.0, 1.0, 1.0),
                                        dr_thumb=-1.0)
    cl["turn"] = InteractionClass("turn", rot_tool_per_m=(5.0, 0.0, 0.0))
    return cl


def test_dr_thumb_moves_contacts_along_the_thumb_axis():
    # Two different tool orientations: the thumb direction turns with the hand.
    rvs = [[math.pi - 0.1, 0, 0], [0, 0, 0.7], [0.3, -0.2, 0.1], [0, 0, 0], [1.0, 0, 0],
           [0, 0, 0]]
    tpl = _template(["free", "toward_thumb", "away_thumb", "carry", "release", "free"], rvs)
    tpl.classes = _old_style_classes()
    R = tpl.poses
    T = adapt(tpl, S60, S70)
    d = T - R
    dr = 0.005
    for j, sign in ((1, +1.0), (2, -1.0)):
        thumb = Rotation.from_rotvec(R[j, 3:]).apply(DEFAULT_THUMB_AXIS)
        np.testing.assert_allclose(d[j, :3], sign * dr * thumb, atol=1e-12)
        assert np.linalg.norm(d[j, :3]) == pytest.approx(0.005)
        np.testing.assert_allclose(d[j, 3:], 0.0, atol=1e-12)
    for j in (0, 3, 4, 5):  # no size rule: unchanged
        np.testing.assert_allclose(d[j], 0.0, atol=1e-12)
    # Same object: nothing moves.
    np.testing.assert_allclose(adapt(tpl, S60, S60), R, atol=1e-12)
    # Smaller object: the other way.
    T50 = adapt(tpl, S60, ObjectSpec.parse("sphere:50"))
    np.testing.assert_allclose(T50[1, :3] - R[1, :3], -d[1, :3], atol=1e-12)


def test_thumb_axis_of_the_template_is_used():
    tpl = _template(["free", "toward_thumb", "free"], [[0, 0, 0]] * 3, thumb_axis=(1.0, 0, 0))
    tpl.classes = _old_style_classes()
    d = adapt(tpl, S60, S70) - tpl.poses
    np.testing.assert_allclose(d[1, :3], [0.005, 0, 0], atol=1e-12)
    # A surface point's "away from the thumb" turns with the thumb axis too.
    # A smaller object: thumb_contact keeps to (-2, -0.4), on the thumb's side (+y here), which
    # moves away from the thumb (-y) by 2 * 5 mm.
    tpl = _template(["free", "thumb_contact", "free"], [[0, 0, 0]] * 3, thumb_axis=(0, 1.0, 0))
    d = adapt(tpl, S60, S50) - tpl.poses
    np.testing.assert_allclose(d[1, :2], [0, -0.010], atol=1e-12)


def test_offset_and_lift_follow_the_classes():
    tpl = _template(["approach", "lift", "carry", "release", "free"], [[0, 0, 0]] * 5)
    off = (0.01, -0.02, 0.003)
    d = adapt(tpl, S60, S60, object_offset_m=off, lift_height_m=0.05) - tpl.poses
    np.testing.assert_allclose(d[0, :3], off, atol=1e-12)  # approach follows the object
    np.testing.assert_allclose(d[1, :3], [0.01, -0.02, 0.053], atol=1e-12)  # and lifts
    np.testing.assert_allclose(d[2, :3], [0, 0, 0.05], atol=1e-12)  # carry: fixed place, lifted
    np.testing.assert_allclose(d[3], 0, atol=1e-12)
    np.testing.assert_allclose(d[4], 0, atol=1e-12)
    with pytest.raises(UserError, match="object offset"):
        adapt(tpl, S60, S60, object_offset_m=(1, 2))


def test_rot_tool_per_m_rotates_in_proportion_to_dr():
    rv0 = [0.2, -0.4, 1.1]
    tpl = _template(["free", "turn", "free"], [rv0] * 3)
    tpl.classes = _old_style_classes()
    T = adapt(tpl, S60, S70)
    r0 = Rotation.from_rotvec(tpl.poses[1, 3:])
    r1 = Rotation.from_rotvec(T[1, 3:])
    rel = (r0.inv() * r1).as_rotvec()  # in the tool frame
    np.testing.assert_allclose(rel, 0.005 * np.array([5.0, 0, 0]), atol=1e-12)
    np.testing.assert_allclose(T[1, :3], tpl.poses[1, :3], atol=1e-12)
    T2 = adapt(tpl, S60, ObjectSpec.parse("sphere:80"))
    ang1 = (r0.inv() * r1).magnitude()
    ang2 = (r0.inv() * Rotation.from_rotvec(T2[1, 3:])).magnitude()
    assert ang2 == pytest.approx(2 * ang1)


def test_adapt_accepts_the_demo_poses_form():
    d = synthetic_demo(120, seed=2)
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=5)
    tpl = make_template(pr.keypoints, d.pose)
    tpl.keypoints[2].class_name = "thumb_contact"
    a = adapt(tpl, S60, S70)
    b = adapt(tpl, d.pose, S60, S70)
    np.testing.assert_allclose(a, b)
    with pytest.raises(UserError, match="demo poses"):
        adapt(tpl, d.pose[:10], S60, S70)
    # Offset and lift height also positionally, as in adapt(template, taught, target, off, lift).
    tpl.keypoints[1].class_name = "lift"
    np.testing.assert_allclose(adapt(tpl, S60, S60, (0.01, 0, 0), 0.02),
                               adapt(tpl, S60, S60, object_offset_m=(0.01, 0, 0),
                                     lift_height_m=0.02))
    np.testing.assert_allclose(adapt(tpl, S60, S60, (0.01, 0, 0), 0.02)[1] - tpl.poses[1],
                               [0.01, 0, 0.02, 0, 0, 0], atol=1e-12)


# --------------------------------------------------------------------------- class files


def test_user_classes_from_toml(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(
        '[classes.wrap]\n'
        'description = "thumb wraps, centre rises with the radius"\n'
        'like = "thumb_contact"\n'
        'dr_base = [0.0, 0.0, 1.0]\n'
        '\n'
        '[classes.approach]\n'
        'offset_gain = [1.0, 1.0, 0.0]\n'
    )
    cl = load_classes(f)
    assert cl["wrap"].surface_point == (1.5, -2.0) and cl["wrap"].dr_base == (0.0, 0.0, 1.0)
    assert cl["wrap"].surface_point_smaller == (-2.0, -0.4)
    assert cl["wrap"].offset_gain == (1.0, 1.0, 1.0)
    assert cl["wrap"].source == f"{f}:1"
    assert cl["approach"].offset_gain == (1.0, 1.0, 0.0)  # a user file may override a built-in
    assert "finger_contact" in cl
    tpl = _template(["free", "wrap", "free"], [[0, 0, 0]] * 3)
    tpl.classes = cl
    d = adapt(tpl, S60, S50) - tpl.poses
    # like thumb_contact on a smaller object ((-2, -0.4), at +y here: 10 mm away from the
    # thumb, -y; the centre's rest height -5.1894 mm, the point 0.4 * 5 mm up from it) plus its
    # own dr_base (5 mm down).
    np.testing.assert_allclose(d[1, :3], [0, -0.010, -0.0051893558 + 0.002 - 0.005], atol=1e-9)


@pytest.mark.parametrize("text,match,line", [
    ("[classes.x\n", "not valid TOML", 1),
    ("[classes.wrap]\ndr_thumb = 1.0\nspeed = 3\n", "unknown field 'speed'", 3),
    ("[classes.wrap]\n\ndr_tool = [1.0, 2.0]\n", "dr_tool must be a list of 3 numbers", 3),
    ("[classes.wrap]\nlift_gain = \"high\"\n", "lift_gain must be a number", 2),
    ("[classes.wrap]\nlike = \"grab\"\n", "like = 'grab' is not a known class", 2),
    ("[classes.Wrap]\ndr_thumb = 1.0\n", "must be lower case", 1),
    ("[wrap]\ndr_thumb = 1.0\n", "unknown top-level key 'wrap'", 1),
    ("# nothing\n", "no classes", None),
    ("[classes.wrap]\ndescription = 3\n", "description must be text", 2),
])
def test_malformed_class_files(tmp_path, text, match, line):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(FileFormatError, match=match) as ei:
        load_classes(f)
    assert ei.value.path == str(f)
    assert ei.value.line == line
    assert str(f) in str(ei.value)


def test_missing_class_file(tmp_path):
    with pytest.raises(UserError, match="classes file not found"):
        load_classes(tmp_path / "nope.toml")


# --------------------------------------------------------------------------- storage


def test_template_dict_round_trip():
    d = synthetic_demo(150, seed=4)
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=6)
    sug = suggest_classes(d.t_s, d.pose, pr.indices, pr.activity, pr.motion)
    tpl = make_template(pr.keypoints, d.pose, sug, tol_mm=3.0, tol_deg=1.5)
    dd = template_to_dict(tpl)
    assert dd["schema_version"] == SCHEMA_VERSION and dd["demo_samples"] == 150
    assert "classes_file" not in dd
    assert {"index", "reason", "class", "suggested_class", "suggestion_reason", "pose"} <= \
        set(dd["keypoints"][0])
    back = template_from_dict(dd)
    assert back.indices == tpl.indices
    assert [k.class_name for k in back.keypoints] == [k.class_name for k in tpl.keypoints]
    np.testing.assert_allclose(back.poses, tpl.poses)
    assert back.tol_mm == 3.0 and back.tol_deg == 1.5
    # TOML round trip through tomli_w/tomllib keeps it valid.
    import tomllib

    import tomli_w

    again = template_from_dict(tomllib.loads(tomli_w.dumps(dd)), demo_pose=d.pose)
    assert again.indices == tpl.indices


def _good_dict():
    kps = [{"index": i, "reason": "r", "class": c, "suggested_class": c,
            "suggestion_reason": ""} for i, c in ((0, "free"), (5, "thumb_contact"), (9, "free"))]
    return {"schema_version": 1, "demo_samples": 10, "tolerance_mm": 2.0, "tolerance_deg": 2.0,
            "thumb_axis": [0.0, 1.0, 0.0], "keypoints": kps}


@pytest.mark.parametrize("edit,field,match", [
    (lambda d: d["keypoints"][1].update(index=12), "keypoints", "outside the demonstration"),
    (lambda d: d["keypoints"][1].update(index=9), "keypoints", "listed twice"),
    (lambda d: d["keypoints"][1].update(index="5"), "keypoints[1].index", "whole sample index"),
    (lambda d: d["keypoints"][1].update({"class": "grab"}), "keypoints[1].class",
     "unknown interaction class 'grab'"),
    (lambda d: d["keypoints"][1].update(suggested_class=3), "keypoints[1].suggested_class",
     "must be a class name"),
    (lambda d: d["keypoints"][1].update(pose=[1, 2]), "keypoints[1].pose", "6 numbers"),
    (lambda d: d.update(demo_samples="ten"), "demo_samples", "whole number"),
    (lambda d: d.update(schema_version=7), "schema_version", "not supported"),
    (lambda d: d.update(thumb_axis=[0, 0, 0]), "thumb_axis", "non-zero"),
    (lambda d: d.update(tolerance_mm=-1), "tolerance_mm", "positive"),
    (lambda d: d.update(keypoints=[]), "keypoints", "non-empty"),
    (lambda d: d["keypoints"].__setitem__(1, "x"), "keypoints[1]", "must be a table"),
    (lambda d: d["keypoints"][0].update(index=1), "keypoints", "first keypoint"),
])
def test_template_from_dict_errors_name_the_field(edit, field, match):
    d = _good_dict()
    template_from_dict(d)  # the unedited one is fine
    edit(d)
    with pytest.raises(FileFormatError, match=match) as ei:
        template_from_dict(d, source="s/template.toml")
    assert ei.value.column == field
    assert "s/template.toml" in str(ei.value)


def test_template_of_another_demo_is_refused():
    with pytest.raises(FileFormatError, match="another recording"):
        template_from_dict(_good_dict(), demo_pose=np.zeros((11, 6)))
    with pytest.raises(FileFormatError, match="another recording"):
        template_from_dict(_good_dict(), n_samples=12)


def test_tag_and_previous_classes_survive_reproposal():
    d = synthetic_demo(150, seed=4)
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=6)
    tpl = make_template(pr.keypoints, d.pose)
    tpl.tag(2, "reorient")
    with pytest.raises(UserError, match="unknown interaction class"):
        tpl.tag(2, "grab")
    with pytest.raises(UserError, match="no keypoint 40"):
        tpl.tag(40, "lift")
    assert tpl.position_of_index(tpl.indices[3]) == 3
    with pytest.raises(UserError, match="not a keypoint"):
        tpl.position_of_index(tpl.indices[3] + 1)
    kps = [Keypoint(i, "x") for i in tpl.indices]
    kps[3] = Keypoint(kps[3].index + 1, "moved")
    again = make_template(kps, d.pose, [("lift", "")] * len(kps), previous=tpl)
    assert again.keypoints[2].class_name == "reorient"  # did not move: keeps its tag
    assert again.keypoints[3].class_name == "lift"  # moved: takes the suggestion


# --------------------------------------------------------------------------- suggestions


def test_suggestions_follow_motion_and_contact():
    d = synthetic_demo(250, seed=1)
    b = d.boundaries
    idx = [0, b["approach"] + 10, b["press"], b["reorient"], b["carry"], b["release"] - 12,
           b["release"], b["retreat"] + 10, 249]
    pr = propose_keypoints(d.t_s, d.pose, d.skin)
    sug = suggest_classes(d.t_s, d.pose, idx, pr.activity, pr.motion)
    got = [s[0] for s in sug]
    assert got[0] == "free" and got[-1] == "free"
    assert got[1] == "approach"
    assert got[2] == "finger_contact"  # index+middle start pressing here
    assert got[3] == "thumb_contact"   # thumb joins
    assert got[4] == "lift"            # arrived rising with the object
    assert got[5] == "carry"           # moving sideways, held, above the first contact
    assert got[6] == "release"         # contact ends
    assert got[7] == "free"            # retreating
    assert all(reason for _, reason in sug)
    assert "thumb" in sug[3][1]


# --------------------------------------------------------------------------- replay


def test_replay_trajectory():
    d = synthetic_demo(200, seed=5)
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=7)
    tpl = make_template(pr.keypoints, d.pose)
    kp = adapt(tpl, S60, S60)
    pert = Perturbation(r_m=0.004, theta_rad=0.7)
    times, poses = replay_trajectory(tpl, d.t_s, kp, pert, taper_s=1.0, rate_hz=10.0)
    n_body = tpl.indices[-1] - tpl.indices[0] + 1
    assert len(times) == n_body + 10 and poses.shape == (n_body + 10, 6)
    np.testing.assert_allclose(times[:n_body], d.t_s - d.t_s[0])  # the demo's own timing
    np.testing.assert_allclose(np.diff(times[n_body - 1:]), 0.1)
    shift = np.array([pert.dx_m, pert.dy_m])
    # Through the keypoints, shifted by the perturbation.
    for i, p in zip(tpl.indices, kp):
        np.testing.assert_allclose(poses[i, :2], p[:2] + shift, atol=1e-12)
        np.testing.assert_allclose(poses[i, 2], p[2], atol=1e-12)
    # Tail: holds the final pose, shift tapered linearly to zero.
    tail = poses[n_body:]
    frac = (tail[:, :2] - kp[-1, :2]) / shift
    np.testing.assert_allclose(frac[:, 0], 1 - np.arange(1, 11) / 10, atol=1e-9)
    np.testing.assert_allclose(tail[-1, :2], kp[-1, :2], atol=1e-12)
    np.testing.assert_allclose(tail[:, 2:], np.repeat(kp[-1:, 2:], 10, axis=0), atol=1e-12)
    # Without perturbation the body is the interpolation between the keypoints.
    t0, p0 = replay_trajectory(tpl, d.t_s, kp, Perturbation())
    np.testing.assert_allclose(p0[:n_body, 2:3], poses[:n_body, 2:3])
    with pytest.raises(UserError, match="samples"):
        replay_trajectory(tpl, d.t_s[:-1], kp, pert)


def test_perturbation_draw_is_seeded():
    a = Perturbation.draw(np.random.default_rng(7), 0.005)
    b = Perturbation.draw(np.random.default_rng(7), 0.005)
    assert (a.r_m, a.theta_rad) == (b.r_m, b.theta_rad) and 0 <= a.r_m <= 0.005


def test_untouched_suggestions_are_renewed_on_reproposal():
    d = synthetic_demo(150, seed=4)
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=6)
    first = make_template(pr.keypoints, d.pose, [("approach", "old")] * len(pr.keypoints))
    first.tag(3, "lift")
    again = make_template(pr.keypoints, d.pose, [("carry", "new")] * len(pr.keypoints),
                          previous=first)
    assert again.keypoints[3].class_name == "lift"  # the operator's tag stays
    assert again.keypoints[2].class_name == "carry"  # an unchanged suggestion is renewed
    assert again.keypoints[2].suggestion_reason == "new"


def test_suggestions_in_a_two_grasp_demo():
    d = synthetic_demo(500, seed=2, cycles=2)
    b = d.boundaries
    idx = sorted({0, b["release"], b["approach#2"] + 10, b["press#2"], b["carry#2"],
                  b["release#2"], 499})
    pr = propose_keypoints(d.t_s, d.pose, d.skin)
    got = dict(zip(idx, (c for c, _ in suggest_classes(d.t_s, d.pose, idx, pr.activity,
                                                        pr.motion))))
    assert got[b["release"]] == "release" and got[b["release#2"]] == "release"
    assert got[b["approach#2"] + 10] == "approach"  # after a release, before the next grasp
    assert got[b["press#2"]] == "finger_contact"
    assert got[b["carry#2"]] == "lift"


def test_suggestion_settings_are_documented_and_used():
    """Every threshold of suggest_classes is a documented field of SuggestionSettings, and the
    settings change the suggestion (here: a lift needs a faster rise)."""
    import dataclasses
    import inspect

    from teachtool.class_suggestions import SuggestionSettings

    src = inspect.getsource(SuggestionSettings).splitlines()
    for f in dataclasses.fields(SuggestionSettings):
        at = next(i for i, line in enumerate(src) if line.strip().startswith(f"{f.name}:"))
        assert src[at - 1].strip().startswith("#:"), f"{f.name} has no #: comment"
    d = synthetic_demo(150, seed=4)
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=7)
    base = suggest_classes(d.t_s, d.pose, pr.indices, pr.activity, pr.motion)
    strict = suggest_classes(d.t_s, d.pose, pr.indices, pr.activity, pr.motion,
                             SuggestionSettings(rise_mm_s=1e9, turn_deg_s=1e9))
    assert "lift" in [c for c, _ in base] and "lift" not in [c for c, _ in strict]
