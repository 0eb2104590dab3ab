"""A real recording replayed on the twin, end to end through the CLI: import-legacy ->
keypoints --until B -> register-twin -> trials, on a committed cut of the shared real recording
test_1650898122 (tests/fixtures/real_cut/README.md), not the twin's scripted demo.

What it pins: unregistered, the real base-frame poses leave the twin's workspace (a rig error,
with a warning that names register-twin); registered, the trials run, the keyframed part is
interpolated between the registered keypoint poses and the samples after B are the registered
recording itself once the perturbation's taper is over; a B that leaves the recording's fast
wrist turn (1.58 rad/s into cut sample 81) in the as-recorded part is refused before any
motion, naming the limit; the real arm's plan keeps the recorded poses."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fakes import clone_session
from teachtool.cli import main
from teachtool.session import Session

CUT = Path(__file__).resolve().parents[1] / "fixtures" / "real_cut" / "cut_1650898122_data.csv"
#: B for the trials: just after the fast turn, so the as-recorded part (83..105) is legal.
B_LEGAL = 82
#: B at the end of the first lift (row 126 of the original): the fast turn replays as recorded.
B_FIRST_LIFT = 66


def run(capsys, root, *argv):
    capsys.readouterr()
    rc = main(["--sessions-dir", str(root), *argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    root = tmp_path_factory.mktemp("sessions")
    assert main(["--sessions-dir", str(root), "import-legacy", str(CUT), "--session", "real",
                 "--json"]) == 0
    return root


def test_registered_real_recording_replays_on_the_twin(imported, tmp_path, capsys):
    root = clone_session(imported, "real", tmp_path)
    rc, out, err = run(capsys, root, "keypoints", "real", "--k", "5", "--until", str(B_LEGAL),
                       "--json")
    assert rc == 0, err
    # unregistered: the real base frame is outside the twin's box, refused before any motion
    rc, out, err = run(capsys, root, "trials", "real", "--n", "1")
    assert rc == 2, err
    assert "refused before any motion" in err and "register-twin real" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (root / "real" / "trials").exists() or not any((root / "real" / "trials").iterdir())

    rc, out, err = run(capsys, root, "register-twin", "real", "--json")
    assert rc == 0, err
    reg_out = json.loads(out)
    assert reg_out["at_sample"] == 48 and "peak summed skin activity" in reg_out["how"]
    s = Session.open(root / "real")
    assert s.meta["twin_registration"]["at_sample"] == 48
    assert "assumed" in s.meta["twin_registration"]["note"]
    # a second registration does not silently replace the first
    rc, out, err = run(capsys, root, "register-twin", "real", "--at", "40")
    assert rc == 2 and "already registered" in err and "--force" in err

    rc, out, err = run(capsys, root, "trials", "real", "--n", "2", "--seed", "5", "--json")
    assert rc == 0, err
    res = json.loads(out)
    assert res["trials"] == 2 and sum(res["counts"].values()) == 2

    from teachtool import twin_registration as tr

    s = Session.open(root / "real")
    reg = tr.from_meta(s.meta, s.path / "session.toml")
    demo = s.load_demo()
    mapped = reg.apply(demo.pose)
    assert np.allclose(mapped[48], reg.twin_contact_pose, atol=1e-9)
    for i in (0, 1):
        t = s.load_trial(i)
        assert t.meta["label"] in ("S1", "F1", "F2", "F3", "F4")
        # each trial records the (assumed, not measured) registration it was replayed through
        assert t.meta["twin_registration"]["at_sample"] == 48
        assert "assumed, not measured" in t.meta["twin_registration"]["note"]
        cmd = np.column_stack([t.recording.extra[c] for c in
                               ("cmd_x", "cmd_y", "cmd_z", "cmd_rx", "cmd_ry", "cmd_rz")])
        assert len(cmd) == len(demo)
        # after B and the 1 s taper of the perturbation: the registered recording, as recorded
        assert np.allclose(cmd[B_LEGAL + 11:], mapped[B_LEGAL + 11:], atol=1e-9)
        # every command of the trial lies in the twin's workspace box
        assert np.all(np.abs(cmd[:, :2]) <= 0.40) and np.all((cmd[:, 2] >= 0) & (cmd[:, 2] <= 0.45))
        # the keypoints (perturbed in x, y only) are the registered recording's poses
        dx, dy = t.meta["perturbation"]["dx_m"], t.meta["perturbation"]["dy_m"]
        kps = [kp["index"] for kp in s.load_template()["keypoints"]]
        assert np.allclose(cmd[kps, 2:], mapped[kps, 2:], atol=1e-9)
        assert np.allclose(cmd[kps, 0] - dx, mapped[kps, 0], atol=1e-9)
        assert np.allclose(cmd[kps, 1] - dy, mapped[kps, 1], atol=1e-9)

    # replacing the registration of a session with trials says so
    rc, out, err = run(capsys, root, "register-twin", "real", "--at", "40", "--force")
    assert rc == 0 and "already has trials 0..1" in err
    s = Session.open(root / "real")
    assert s.meta["twin_registration"]["at_sample"] == 40
    assert s.meta["twin_registration"]["how"] == "--at given by the user"
    assert s.load_trial(0).meta["twin_registration"]["at_sample"] == 48  # what trial 0 used
    reg = tr.from_meta(s.meta, s.path / "session.toml")
    mapped = reg.apply(demo.pose)
    # the real arm's plan keeps the recorded base-frame poses
    from teachtool.replay import plan_inputs_from_session

    real = plan_inputs_from_session(s, on_twin=False)
    assert real["registration"] is None
    assert np.allclose(real["demo_pose"], demo.pose)
    twin = plan_inputs_from_session(s, on_twin=True)
    assert np.allclose(twin["demo_pose"], mapped)


def test_fast_turn_after_b_is_refused_before_any_motion(imported, tmp_path, capsys):
    root = clone_session(imported, "real", tmp_path)
    assert run(capsys, root, "register-twin", "real", "--at", "48")[0] == 0
    rc, out, err = run(capsys, root, "keypoints", "real", "--k", "5", "--until",
                       str(B_FIRST_LIFT))
    assert rc == 0, err
    rc, out, err = run(capsys, root, "trials", "real", "--n", "1")
    assert rc == 2
    assert "refused before any motion" in err and "sample 81" in err
    assert "max_angular_speed_rad_s" in err and "after the last keypoint" in err
    assert Session.open(root / "real").trial_indices() == []


def test_register_twin_usage_errors(imported, tmp_path, capsys):
    root = clone_session(imported, "real", tmp_path)
    rc, out, err = run(capsys, root, "register-twin", "real", "--at", "106")
    assert rc == 2 and "--at 106: the demonstration has samples 0..105" in err
    assert "twin_registration" not in Session.open(root / "real").meta
    rc, out, err = run(capsys, root, "register-twin", "real", "--at", "-1")
    assert rc == 2 and "--at" in err
    rc, out, err = run(capsys, root, "register-twin", "nosuch")
    assert rc == 2 and "nosuch" in err


def test_malformed_registration_in_session_toml_is_one_line(imported, tmp_path, capsys):
    root = clone_session(imported, "real", tmp_path)
    assert run(capsys, root, "register-twin", "real")[0] == 0
    assert run(capsys, root, "keypoints", "real", "--k", "5", "--until", str(B_LEGAL))[0] == 0
    f = root / "real" / "session.toml"
    text = f.read_text()
    f.write_text(text.replace("at_sample = 48", "at_sample = \"x\""))
    rc, out, err = run(capsys, root, "trials", "real", "--n", "1")
    assert rc == 2 and "twin_registration.at_sample" in err and "session.toml" in err
    assert "Traceback" not in err
