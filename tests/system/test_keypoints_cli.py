"""The keypoints / classes / tag commands on a small session written in tmp_path (a synthetic
demo with known phase boundaries), and on the real recordings imported when present."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from teachtool.cli import main
import teachtool.session as session_mod
from teachtool.keypoints import max_error
from teachtool.synthetic_demo import synthetic_demo
from teachtool.types import Sample

from fakes import REAL_DATA

REAL = REAL_DATA


def _make_session(root: Path, name="syn", n=250, seed=1, boundaries=True):
    d = synthetic_demo(n, seed=seed, skin_missing_rows=3)
    meta = {"rig": "synthetic", "object": "sphere:60:34", "source": "test"}
    if boundaries:
        meta["phase_boundaries"] = {k: int(v) for k, v in d.boundaries.items()}
    s = session_mod.Session.create(root, name, meta)
    with s.demo_writer() as w:
        for i in range(n):
            w.append(Sample(n=i, t_s=float(d.t_s[i] - d.t_s[0]), pose=d.pose[i], skin=d.skin[i]))
    return s, d


def _run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_keypoints_k7_json_scores_against_boundaries(tmp_path, capsys):
    s, d = _make_session(tmp_path)
    rc, out, err = _run(capsys, "keypoints", "syn", "--k", "7", "--json",
                        "--sessions-dir", str(tmp_path))
    assert rc == 0, err
    obj = json.loads(out)
    assert obj["session"] == "syn"
    assert len(obj["indices"]) == 8 and obj["indices"][0] == 0 and obj["indices"][-1] == 249
    assert obj["score"] >= 6 and obj["score_of"] == 8
    assert [k["index"] for k in obj["keypoints"]] == obj["indices"]
    for k in obj["keypoints"]:
        assert k["reason"] and k["class"] and k["suggested_class"]
        assert isinstance(k["t_s"], float)
    saved = tomllib.loads((s.path / "template.toml").read_text())
    assert [k["index"] for k in saved["keypoints"]] == obj["indices"]
    assert saved["demo_samples"] == 250


def test_keypoints_auto_table_and_tolerance(tmp_path, capsys):
    s, d = _make_session(tmp_path)
    rc, out, err = _run(capsys, "keypoints", str(s.path), "--auto", "--tol-mm", "3",
                        "--tol-deg", "3")
    assert rc == 0, err
    assert "keypoints (auto, within 3 mm / 3°)" in out
    assert "score:" in out and "within 3 samples of a phase boundary" in out
    assert "first sample" in out and "contact onset" in out
    rc, out, _ = _run(capsys, "keypoints", str(s.path), "--tol-mm", "3", "--tol-deg", "3",
                      "--json")
    obj = json.loads(out)
    assert obj["max_error_mm"] <= 3.0 and obj["max_error_deg"] <= 3.0
    mm, deg = max_error(d.t_s, d.pose, obj["indices"])
    assert mm <= 3.0 and deg <= 3.0


def test_tag_by_position_and_sample_and_keep_on_reproposal(tmp_path, capsys):
    s, _ = _make_session(tmp_path)
    sd = str(tmp_path)
    assert _run(capsys, "keypoints", "syn", "--k", "7", "--sessions-dir", sd)[0] == 0
    t = tomllib.loads((s.path / "template.toml").read_text())
    idx = [k["index"] for k in t["keypoints"]]
    rc, out, _ = _run(capsys, "tag", "syn", "3", "reorient", "--sessions-dir", sd, "--json")
    assert rc == 0
    obj = json.loads(out)
    assert obj["keypoint"] == 3 and obj["index"] == idx[3] and obj["class"] == "reorient"
    rc, out, _ = _run(capsys, "tag", "syn", f"@{idx[5]}", "none", "--sessions-dir", sd)
    assert rc == 0 and "-> free" in out
    t = tomllib.loads((s.path / "template.toml").read_text())
    assert t["keypoints"][3]["class"] == "reorient" and t["keypoints"][5]["class"] == "free"
    # Re-proposing with the same k keeps the tags of keypoints that did not move.
    assert _run(capsys, "keypoints", "syn", "--k", "7", "--sessions-dir", sd)[0] == 0
    t = tomllib.loads((s.path / "template.toml").read_text())
    assert t["keypoints"][3]["class"] == "reorient"
    # --set keeps them too where the sample is unchanged.
    new = idx[:3] + [idx[3]] + [idx[3] + 5] + idx[5:]
    new = sorted(set(new))
    rc, out, err = _run(capsys, "keypoints", "syn", "--set", ",".join(map(str, new)),
                        "--sessions-dir", sd, "--json")
    assert rc == 0, err
    obj = json.loads(out)
    assert obj["indices"] == new
    by = {k["index"]: k for k in obj["keypoints"]}
    assert by[idx[3]]["class"] == "reorient"


@pytest.mark.parametrize("argv,match", [
    (["tag", "syn", "2", "grab"], "unknown interaction class 'grab'; known classes: approach"),
    (["tag", "syn", "40", "lift"], "no keypoint 40"),
    (["tag", "syn", "@7", "lift"], "sample 7 is not a keypoint"),
    (["tag", "syn", "x", "lift"], "expected a list position"),
    (["keypoints", "syn", "--set", "0,50,40,249"], "increasing order"),
    (["keypoints", "syn", "--set", "0,50,50,249"], "listed twice"),
    (["keypoints", "syn", "--set", "0,50,300"], "outside the demonstration"),
    (["keypoints", "syn", "--set", "3,50,249"], "first keypoint must be"),
    (["keypoints", "syn", "--set", "0,a,249"], "not a sample index"),
    (["keypoints", "syn", "--k", "0"], "--k: must be a whole number in [1, 1000] (got 0)"),
    (["keypoints", "syn", "--tol-mm", "0"], "--tol-mm: must be a finite number in (0, 1000] mm"),
    (["keypoints", "syn", "--until", "300"], "--until '300': sample 300 is outside 1..249"),
    (["keypoints", "syn", "--until", "abc"], "expected a sample index (e.g. 108) or seconds"),
    (["keypoints", "syn", "--until", "99s"], "outside the demonstration"),
    (["keypoints", "syn", "--until", "100", "--set", "0,50,120"], "after the end of the keyframed"),
    (["keypoints", "syn", "--until", "100", "--set", "0,50,90"],
     "the end of the keyframed part (100)"),
    (["keypoints", "syn", "--until", "100", "--compare", "50,150"],
     "outside the keypoint range 0..100"),
    (["keypoints", "syn", "--compare", "10,x"], "--compare: item 1 ('x') is not a sample index"),
    (["keypoints", "syn", "--compare", "10,400"], "outside the keypoint range 0..249"),
    (["keypoints", "syn", "--compare", "10,10"], "listed twice"),
    (["keypoints", "nosuch"], "no such session"),
])
def test_user_errors_exit_2_with_one_line(tmp_path, capsys, argv, match):
    _make_session(tmp_path)
    assert _run(capsys, "keypoints", "syn", "--k", "7", "--sessions-dir", str(tmp_path))[0] == 0
    rc, out, err = _run(capsys, *argv, "--sessions-dir", str(tmp_path))
    assert rc == 2
    assert match in err
    assert len(err.strip().splitlines()) == 1
    assert out == ""


def test_compare_scores_hand_picks_text_and_json(tmp_path, capsys):
    s, d = _make_session(tmp_path)
    sd = str(tmp_path)
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "7", "--json", "--sessions-dir", sd)
    plain = json.loads(out)["indices"]
    tpl_plain = (s.path / "template.toml").read_text()
    inner = plain[1:-1]
    # Picks: three interior keypoints shifted by 2 samples (match), one far from any (miss),
    # and the forced first/last (not counted).
    far = next(i for i in range(5, 245) if min(abs(i - j) for j in plain) > 10)
    picks = [0, inner[0] + 2, inner[1] - 2, inner[2], far, 249]
    rc, out, err = _run(capsys, "keypoints", "syn", "--k", "7", "--json", "--compare",
                        ",".join(map(str, picks)), "--sessions-dir", sd)
    assert rc == 0, err
    obj = json.loads(out)
    c = obj["compare"]
    assert c["of"] == 4 and c["matched"] == 3 and c["missed"] == [far]
    assert c["tol_samples"] == 3 and c["picks"] == sorted(picks)
    assert len(c["extra"]) == len(inner) - 3
    # The template is written as the mode would without --compare.
    assert obj["indices"] == plain
    assert (s.path / "template.toml").read_text() == tpl_plain
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "7", "--compare",
                      ",".join(map(str, picks)), "--sessions-dir", sd)
    assert rc == 0
    assert f"compare: 3 of 4 interior picks matched within 3 samples (one-to-one); missed {far}" \
        in out


def test_bad_compare_leaves_the_template(tmp_path, capsys):
    s, _ = _make_session(tmp_path)
    sd = str(tmp_path)
    assert _run(capsys, "keypoints", "syn", "--k", "7", "--sessions-dir", sd)[0] == 0
    before = (s.path / "template.toml").read_text()
    rc, _, err = _run(capsys, "keypoints", "syn", "--k", "3", "--compare", "5,999",
                      "--sessions-dir", sd)
    assert rc == 2 and "--compare" in err
    assert (s.path / "template.toml").read_text() == before


def test_until_modes_and_template(tmp_path, capsys):
    s, d = _make_session(tmp_path)
    sd = str(tmp_path)
    sec = float(d.t_s[150] - d.t_s[0])
    for mode in (["--k", "5"], ["--auto"], ["--set", "0,40,90,150"]):
        rc, out, err = _run(capsys, "keypoints", "syn", *mode, "--until", f"{sec:.2f}s",
                            "--json", "--sessions-dir", sd)
        assert rc == 0, err
        obj = json.loads(out)
        assert obj["until"] == 150 and obj["indices"][0] == 0 and obj["indices"][-1] == 150
        saved = tomllib.loads((s.path / "template.toml").read_text())
        assert saved["until"] == 150 and saved["keypoints"][-1]["index"] == 150
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "5", "--until", "150",
                      "--sessions-dir", sd)
    assert rc == 0 and "keyframed samples 0..150" in out and "151..249 replay as recorded" in out
    # Without --until the whole demonstration again: the template forgets B.
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "5", "--json", "--sessions-dir", sd)
    assert json.loads(out)["until"] is None
    assert "until" not in tomllib.loads((s.path / "template.toml").read_text())


@pytest.mark.parametrize("stem,until,b,picks", [
    ("test_1650898122", "126", 126, "33,62,71,97,108,113"),
    ("test_1629809747", "5.5s", 55, "17,25,31,39,52"),
])
def test_real_recordings_every_mode_with_until(tmp_path, capsys, stem, until, b, picks):
    path = REAL / f"{stem}_data.csv"
    if not path.exists():
        pytest.skip(f"real recording {path} not present (it ships only with the project's data)")
    sd = str(tmp_path)
    assert _run(capsys, "import-legacy", str(path), "--session", "r", "--sessions-dir", sd)[0] == 0
    for mode in (["--k", "7"], ["--auto"], ["--set", f"0,20,40,{b}"]):
        rc, out, err = _run(capsys, "keypoints", "r", *mode, "--until", until, "--compare",
                            picks, "--json", "--sessions-dir", sd)
        assert rc == 0, err
        obj = json.loads(out)
        assert obj["until"] == b and obj["indices"][-1] == b and obj["compare"]["of"] >= 4
        if mode[0] != "--set":
            assert obj["max_error_mm"] >= 0 and all(k["reason"] for k in obj["keypoints"])


def test_tag_without_template(tmp_path, capsys):
    _make_session(tmp_path)
    rc, _, err = _run(capsys, "tag", "syn", "1", "lift", "--sessions-dir", str(tmp_path))
    assert rc == 2 and "no template yet" in err


def test_classes_command_and_user_class_file(tmp_path, capsys):
    rc, out, _ = _run(capsys, "classes", "--json")
    assert rc == 0
    rows = {c["name"]: c for c in json.loads(out)["classes"]}
    for n in ("approach", "finger_contact", "thumb_contact", "reorient", "lift", "carry",
              "release", "free"):
        assert n in rows
    # every grasp class carries the same flat-topped and cylinder points
    for n in ("approach", "finger_contact", "thumb_contact", "reorient"):
        assert rows[n]["flat_round_points"] == [[1.0, 1.0], [0.0, 1.0]], n
        assert rows[n]["cylinder_point"] == [0.5, 0.0, 1.0], n
        assert rows[n]["cylinder_pinch_point"] == [0.8, -0.5, 1.0], n
        assert rows[n]["cylinder_pinch_below_m"] == 0.0525, n
    rc, out, _ = _run(capsys, "classes")
    assert "thumb_contact" in out and "flank facing the thumb" in out
    f = tmp_path / "mine.toml"
    f.write_text('[classes.wrap]\nlike = "thumb_contact"\ndr_base = [0.0, 0.0, 1.0]\n')
    rc, out, _ = _run(capsys, "classes", "--classes", str(f))
    assert rc == 0 and "wrap" in out and str(f) in out
    bad = tmp_path / "bad.toml"
    bad.write_text('[classes.wrap]\ndr_thumb = 1.0\ndr_tool = "up"\n')
    rc, out, err = _run(capsys, "classes", "--classes", str(bad))
    assert rc == 2 and f"{bad}:3:" in err and "dr_tool" in err
    # tag with a user class: remembered by the template, usable afterwards without --classes.
    s, _ = _make_session(tmp_path)
    sd = str(tmp_path)
    assert _run(capsys, "keypoints", "syn", "--k", "5", "--sessions-dir", sd)[0] == 0
    rc, _, err = _run(capsys, "tag", "syn", "2", "wrap", "--sessions-dir", sd)
    assert rc == 2 and "unknown interaction class 'wrap'" in err
    rc, _, err = _run(capsys, "tag", "syn", "2", "wrap", "--classes", str(f), "--sessions-dir", sd)
    assert rc == 0, err
    rc, _, err = _run(capsys, "tag", "syn", "3", "wrap", "--sessions-dir", sd)
    assert rc == 0, err
    t = tomllib.loads((s.path / "template.toml").read_text())
    assert t["classes_file"] == str(f.resolve())
    assert t["keypoints"][2]["class"] == "wrap" and t["keypoints"][3]["class"] == "wrap"


def test_no_boundaries_no_score(tmp_path, capsys):
    _make_session(tmp_path, boundaries=False)
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "4", "--json",
                      "--sessions-dir", str(tmp_path))
    assert rc == 0 and "score" not in json.loads(out)


@pytest.mark.parametrize("stem", ["test_1650898122", "test_1629809747"])
def test_real_recordings_imported(tmp_path, capsys, stem):
    path = REAL / f"{stem}_data.csv"
    if not path.exists():
        pytest.skip(f"real recording {path} not present (it ships only with the project's data)")
    sd = str(tmp_path)
    rc, _, err = _run(capsys, "import-legacy", str(path), "--session", "real", "--sessions-dir", sd)
    assert rc == 0, err
    rc, out, err = _run(capsys, "keypoints", "real", "--auto", "--json", "--sessions-dir", sd)
    assert rc == 0, err
    obj = json.loads(out)
    assert obj["max_error_mm"] <= 2.0 and obj["max_error_deg"] <= 2.0
    assert all(k["reason"] for k in obj["keypoints"])
    rec = session_mod.Session.open(tmp_path / "real").load_demo()
    mm, deg = max_error(rec.t_s, rec.pose, obj["indices"])
    assert mm <= 2.0 + 1e-9 and deg <= 2.0 + 1e-9
    rc, out, _ = _run(capsys, "keypoints", "real", "--k", "7", "--json", "--sessions-dir", sd)
    assert rc == 0 and len(json.loads(out)["indices"]) == 8


def test_thumb_axis_option_and_session_meta(tmp_path, capsys):
    s, _ = _make_session(tmp_path)
    sd = str(tmp_path)
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "3", "--json", "--sessions-dir", sd)
    assert json.loads(out)["thumb_axis"] == [0.0, 1.0, 0.0]
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "3", "--json", "--thumb-axis=-2,0,0",
                      "--sessions-dir", sd)
    assert rc == 0 and json.loads(out)["thumb_axis"] == [-1.0, 0.0, 0.0]
    # Kept by the template on a re-proposal.
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "4", "--json", "--sessions-dir", sd)
    assert json.loads(out)["thumb_axis"] == [-1.0, 0.0, 0.0]
    rc, _, err = _run(capsys, "keypoints", "syn", "--thumb-axis", "0,0", "--sessions-dir", sd)
    assert rc == 2 and "--thumb-axis" in err
    # A session that says where its thumb is (e.g. the twin) sets a new template's axis.
    (s.path / "template.toml").unlink()
    meta = session_mod.Session.open(s.path)
    meta.meta["thumb_axis"] = [0.0, 0.0, 1.0]
    meta.save_meta()
    rc, out, _ = _run(capsys, "keypoints", "syn", "--k", "3", "--json", "--sessions-dir", sd)
    assert json.loads(out)["thumb_axis"] == [0.0, 0.0, 1.0]
