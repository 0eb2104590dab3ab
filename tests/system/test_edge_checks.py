"""The cases of issue 12, section 3, one by one: each ends with one line on stderr and exit 2
before any work starts (no trial, no session, no file written), and a rig fault still exits 3.
The walk over every numeric option is ``test_cli_numbers.py``; these are the cases the issue
found plus the checks that need more than argparse (object and rig specs, files, model files,
the held-out share)."""

from __future__ import annotations

import copy

import pytest

from teachtool.cli import main

from fakes import make_session


@pytest.fixture
def root(tmp_path):
    r = tmp_path / "sessions"
    make_session(r, "s")  # 120 samples, a 5-keypoint template
    return r


def _run(capsys, root, *argv):
    rc = main(["--sessions-dir", str(root), "--models-dir", str(root.parent / "models"), *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_refused(rc, out, err, root, *needles):
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err and out == ""
    for n in needles:
        assert n in lines[0], lines[0]
    # nothing started: no trial, no new session
    assert not (root / "s" / "trials").exists() or not any((root / "s" / "trials").iterdir())
    assert sorted(p.name for p in root.iterdir()) == ["s"]


@pytest.mark.parametrize("argv,needles", [
    (["trials", "s", "--temperature-c", "-300"], ["--temperature-c", "[-40, 125] °C", "-300"]),
    (["trials", "s", "--temperature-c", "nan"], ["--temperature-c", "(got nan)"]),
    (["trials", "s", "--temperature-c", "1e6"], ["--temperature-c", "(got 1e6)"]),
    (["trials", "s", "--seed", "-1"], ["--seed", "whole number in [0, 4294967295]"]),
    (["record", "--session", "r", "--object", "sphere:0.001", "--duration", "1"],
     ["--object", "sphere:0.001", "diameter", "[10, 150] mm"]),
    (["trials", "s", "--object", "sphere:300"],
     ["--object", "sphere:300", "diameter", "[10, 150] mm"]),
    (["import-legacy", "x_data.csv", "--session", "r", "--object", "cylinder:40x5"],
     ["--object", "height", "(got 5)"]),
    (["trials", "s", "--object", "box:40x40x1.2.3"], ["height", "'1.2.3'"]),
    (["keypoints", "s", "--k", "120"], ["k=120", "120"]),
    (["keypoints", "s", "--k", "5000"], ["--k", "[1, 1000]"]),
    (["keypoints", "s", "--tol-mm", "nan"], ["--tol-mm", "(got nan)"]),
    (["keypoints", "s", "--tol-deg", "nan"], ["--tol-deg", "(got nan)"]),
    (["trials", "s", "--perturb-mm", "nan", "--json"], ["--perturb-mm", "[0, 100] mm"]),
    (["record", "--session", "r", "--duration", "nan"], ["--duration", "(0, 86400] s"]),
    (["trials", "s", "--warmup", "-5"], ["--warmup", "[0, 10000] samples"]),
    (["skin-emulator", "--frames", "-1"], ["--frames", "whole number"]),
    (["trials", "s", "--recover-step-mm", "nan,0"], ["--recover-step-mm", "item 1"]),
    (["keypoints", "s", "--thumb-axis", "0,inf,0"], ["--thumb-axis", "item 2"]),
])
def test_issue_cases_are_refused_before_any_work(capsys, root, argv, needles):
    _assert_refused(*_run(capsys, root, *argv), root, *needles)


@pytest.mark.parametrize("argv,needles", [
    # --rig names both halves: 'ur5' is only an arm. A spec is usage (2), not a rig fault (3).
    (["trials", "s", "--rig", "ur5:HOST", "--n", "1"],
     ["--rig 'ur5:HOST'", "'ur5' is an arm only", "--arm ur5:HOST", "--skin serial:PORT"]),
    (["record", "--session", "r", "--rig", "ur5:HOST", "--duration", "1"],
     ["'ur5' is an arm only"]),
    (["trials", "s", "--rig", "serial:/dev/ttyACM0"], ["'serial' is a skin only"]),
    (["trials", "s", "--rig", "robot"], ["--rig 'robot'", "expected 'twin'"]),
    (["trials", "s", "--arm", "ur6:h"], ["--arm 'ur6:h'", "unknown arm", "ur5:HOST"]),
    (["trials", "s", "--arm", "ur5"], ["--arm 'ur5'", "needs the controller's address"]),
    (["record", "--session", "r", "--arm", "twin", "--skin", "serial:/dev/x@fast",
      "--duration", "1"], ["--skin 'serial:/dev/x@fast'", "baud", "'fast'"]),
    (["record", "--session", "r", "--skin", "usb:/dev/x", "--duration", "1"],
     ["--skin 'usb:/dev/x'", "unknown skin"]),
    (["check-rig", "--skin", "serial:/dev/x@12"], ["baud", "[300, 4000000]"]),
])
def test_rig_specs_are_usage_mistakes(capsys, root, argv, needles):
    _assert_refused(*_run(capsys, root, *argv), root, *needles)


def test_a_rig_fault_still_exits_3(capsys, root, monkeypatch):
    from teachtool.commands import sessions
    from teachtool.rig.base import RigFault

    def faulty(args):
        raise RigFault("protective stop (test)")

    # register() reads the handler when main() builds the parser, so the patch reaches it.
    monkeypatch.setattr(sessions, "run_sessions", faulty)
    rc, out, err = _run(capsys, root, "sessions")
    assert rc == 3 and err.strip() == "teachtool: rig error: protective stop (test)"


def test_export_legacy_never_writes_over_a_file_given_as_out(capsys, root, tmp_path):
    target = tmp_path / "results.csv"
    target.write_text("precious\n")
    for extra in ([], ["--force"]):
        rc, out, err = _run(capsys, root, "export-legacy", "s", "--out", str(target), *extra)
        _assert_refused(rc, out, err, root, str(target), "is a file, not a folder")
        assert target.read_text() == "precious\n"


@pytest.mark.parametrize("content", [bytes(range(256)) * 8, "é".encode("latin-1") * 100 + b"\n"])
def test_skin_emulator_refuses_a_binary_file_in_one_line(capsys, root, tmp_path, content):
    f = tmp_path / "blob.bin"
    f.write_bytes(content)
    rc, out, err = _run(capsys, root, "skin-emulator", "--from", str(f), "--frames", "1")
    _assert_refused(rc, out, err, root, str(f), "CSV text file")


def test_skin_emulator_refuses_a_non_finite_skin_value(capsys, root, tmp_path):
    f = tmp_path / "d.csv"
    f.write_text(",".join(f"s{i}" for i in range(32)) + "\n" + ",".join(["6500"] * 31 + ["nan"])
                 + "\n")
    rc, out, err = _run(capsys, root, "skin-emulator", "--from", str(f), "--frames", "1")
    _assert_refused(rc, out, err, root, f"{f}:2", "not a finite number")


@pytest.mark.parametrize("toml,needles", [
    ('[ur5]\nstale_timeout_s = "fast"\n', ["[ur5] stale_timeout_s", "(0, 10] s", "'fast'"]),
    ("[ur5]\ngain = 5000\n", ["[ur5] gain", "[100, 2000]"]),
    ("[ur5]\nuse_io = 1\n", ["[ur5] use_io", "true or false"]),
    ("[ur5]\nfrequency_hz = -5\n", ["[ur5] frequency_hz", "or -1"]),
    ("[twin.safety]\nworkspace_min_m = 3\n", ["[twin.safety]", "workspace_min_m", "3 finite"]),
    ('[ur5.safety]\nmax_speed_m_s = "x"\n', ["[ur5.safety]", "max_speed_m_s"]),
    ("[twin.safety]\nmax_perturbation_m = nan\n", ["max_perturbation_m"]),
])
def test_rig_config_values_of_the_wrong_type_name_the_key(capsys, root, tmp_path, toml, needles):
    p = tmp_path / "rig.toml"
    p.write_text(toml)
    rc, out, err = _run(capsys, root, "trials", "s", "--n", "1", "--rig-config", str(p))
    _assert_refused(rc, out, err, root, str(p), *needles)


def test_rig_config_frequency_minus_one_means_the_controllers_rate(tmp_path):
    from teachtool.rig.factory import load_rig_config

    p = tmp_path / "rig.toml"
    p.write_text("[ur5]\nfrequency_hz = -1\nstale_timeout_s = 1\n")
    opts = load_rig_config(p)["ur5"]
    assert opts["frequency_hz"] == -1.0 and opts["stale_timeout_s"] == 1.0


# --------------------------------------------------------------------------- model files


@pytest.fixture(scope="module")
def model_payload(tmp_path_factory):
    import torch

    from fakes import train_tiny_model

    p = train_tiny_model(tmp_path_factory.mktemp("m") / "tiny.pt")
    return torch.load(p, map_location="cpu", weights_only=True)


def _nan_first_weight(d):
    import torch

    d["state_dict"][next(iter(d["state_dict"]))] = torch.full_like(
        next(iter(d["state_dict"].values())), float("nan"))


@pytest.mark.parametrize("tamper,needles", [
    (lambda d: d["model_config"].update(hidden1=-5), ["model_config.hidden1", "[1, 4096]"]),
    (lambda d: d["model_config"].update(hidden2=0), ["model_config.hidden2"]),
    (lambda d: d["model_config"].update(rate_hz="fast"), ["model_config.rate_hz", "'fast'"]),
    (lambda d: d["model_config"].update(dropout=1.0), ["model_config.dropout", "[0, 1)"]),
    (lambda d: d["model_config"].update(channels=[0, 1, 99]), ["channels[2]"]),
    (_nan_first_weight, ["NaN or infinite"]),
    (lambda d: d["normaliser"]["scale_counts"].__setitem__(3, 0.0),
     ["normaliser.scale_counts[3]", "(got 0)"]),
    (lambda d: d["normaliser"].update(input_clip=float("inf")), ["normaliser.input_clip"]),
])
def test_model_files_with_bad_numbers_are_refused_when_read(capsys, root, tmp_path,
                                                            model_payload, tamper, needles):
    import torch

    d = copy.deepcopy(model_payload)
    tamper(d)
    p = tmp_path / "bad.pt"
    torch.save(d, p)
    rc, out, err = _run(capsys, root, "trials", "s", "--n", "1", "--predict", str(p))
    _assert_refused(rc, out, err, root, str(p), *needles)


def test_the_untampered_model_loads(tmp_path, model_payload):
    import torch

    from teachtool.predict.io import load_model

    p = tmp_path / "ok.pt"
    torch.save(copy.deepcopy(model_payload), p)
    assert load_model(p, expect_channels=32).config.hidden1 == 12


# --------------------------------------------------------------------------- held-out share


@pytest.mark.parametrize("held_out,needle", [
    (1000, "asks for 1000 of the 30 usable trials"),
    (29, "at most"),
    (0.99, "asks for 30 of the 30"),
    (2.5, "whole number"),
])
def test_a_held_out_share_the_trials_cannot_give_is_refused(held_out, needle):
    """``--held-out 1000`` of 30 trials used to train silently on a handful."""
    from teachtool.errors import UserError
    from teachtool.predict.config import ModelConfig, TrainConfig
    from teachtool.predict.synthetic import synthetic_dataset
    from teachtool.predict.train import train_model

    cfg = TrainConfig(model=ModelConfig(hidden1=4, hidden2=2), epochs=1, augment_factor=10,
                      clips_per_draw=10, held_out=held_out, threads=1)
    with pytest.raises(UserError, match="held-out") as e:
        train_model(synthetic_dataset(30, seed=0, duration_s=20.0), cfg, seed=0)
    assert needle in str(e.value)
