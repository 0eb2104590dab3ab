"""The twin's scene and physics parameters: the hand's documented parameters are what MuJoCo
compiles (a silently wrong rest angle changes every outcome), the receptor layout follows the
channel map, the object rests in its recess, posture variation is seeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from teachtool.rig.twin.scene import (  # noqa: E402
    DEFAULT_HAND, DEFAULT_SCENE, DEG, build_mjcf, object_rest_z, receptor_layout,
)
from teachtool.rig.twin.sim import TwinSim, joints_to_pose, pose_to_joints  # noqa: E402
from teachtool.types import CHANNEL_MAP, ObjectSpec  # noqa: E402

HIGH = np.array([-0.12, 0.0, 0.25, 0.0, 0.0, 0.0])  # wrist well clear of everything


@pytest.fixture(scope="module")
def sim():
    return TwinSim()


def test_tuned_hand_parameters_are_pinned():
    # These numbers were tuned against the paper's outcome statistics (BENCHMARKS.md); a change
    # here must be deliberate and re-tuned.
    h = DEFAULT_HAND
    assert [f.name for f in h.fingers] == ["thumb", "index", "middle"]
    th, ix, mi = h.fingers
    assert np.allclose(np.array(th.rest_rad) / DEG, [0, 55])
    assert np.allclose(np.array(ix.rest_rad) / DEG, [0, 65, 60])
    assert ix.rest_rad == mi.rest_rad
    assert ix.stiffness_nm_per_rad == (0.41, 0.195, 0.0975)
    assert th.stiffness_nm_per_rad == (0.44, 0.22)
    assert th.base_m == (0.0396, 0.0, -0.0296)
    assert DEFAULT_SCENE.recess_ring_radius_m == pytest.approx(0.008)
    assert h.rest_jitter_rad == pytest.approx(1 * DEG)
    assert h.stiffness_jitter_frac == pytest.approx(0.05) and h.friction_jitter_frac == 0.0
    assert ix.friction[0] == pytest.approx(0.22) and h.friction[0] == pytest.approx(0.5)
    assert DEFAULT_SCENE.timestep_s == pytest.approx(0.002)


def test_compiled_springs_match_the_parameters(sim):
    # springref and range follow the compiler's angle unit: the scene must compile in radians.
    m = sim.model
    for f in DEFAULT_HAND.fingers:
        for j, rest in enumerate(f.rest_rad):
            jid = m.joint(f"{f.name}_j{j}").id
            assert m.qpos_spring[m.jnt_qposadr[jid]] == pytest.approx(rest, abs=1e-9)
            assert m.jnt_stiffness[jid] == pytest.approx(f.stiffness_nm_per_rad[j])
            lo, hi = m.jnt_range[jid]
            assert lo == pytest.approx(DEFAULT_HAND.joint_range_rad[0])
            assert hi == pytest.approx(DEFAULT_HAND.joint_range_rad[1])
    assert m.opt.timestep == pytest.approx(DEFAULT_SCENE.timestep_s)


def test_rest_posture_holds_when_nothing_touches(sim):
    sim.reset(None, HIGH)
    assert np.allclose(sim.finger_angles(), sim.rest_angles(), atol=1e-9)
    sim.advance_to(0.5)
    assert np.abs(sim.finger_angles() - sim.rest_angles()).max() < 0.5 * DEG
    assert np.allclose(sim.receptor_force(), 0.0)
    assert np.abs(sim.receptor_bend()).max() < 0.5 * DEG


def test_posture_variation_is_seeded_and_bounded(sim):
    sim.reset(7, HIGH)
    a = sim.rest_angles()
    sim.reset(7, HIGH)
    assert np.array_equal(a, sim.rest_angles())
    sim.reset(8, HIGH)
    b = sim.rest_angles()
    assert not np.array_equal(a, b)
    sim.reset(None, HIGH)
    nominal = sim.rest_angles()
    assert np.abs(a - nominal).max() <= DEFAULT_HAND.rest_jitter_rad + 1e-12
    assert np.abs(a - nominal).max() > 0


def test_load_variation_is_seeded_bounded_and_restored_and_off_when_zero():
    import dataclasses
    # Off: a seeded reset leaves every stiffness and friction nominal.
    plain = TwinSim(hand=dataclasses.replace(DEFAULT_HAND, stiffness_jitter_frac=0.0,
                                             friction_jitter_frac=0.0))
    k0, mu0 = plain.model.jnt_stiffness.copy(), plain.model.geom_friction.copy()
    plain.reset(7, HIGH)
    assert np.array_equal(plain.model.jnt_stiffness, k0)
    assert np.array_equal(plain.model.geom_friction, mu0)
    # The committed twin: stiffness within ±5 %, friction as it is.
    dflt = TwinSim()
    dflt.reset(7, HIGH)
    r = dflt.model.jnt_stiffness[dflt._fj] / k0[dflt._fj]
    assert np.all(np.abs(r - 1) <= 0.05 + 1e-12) and np.abs(r - 1).max() > 0.005
    assert np.array_equal(dflt.model.geom_friction, mu0)
    hand = dataclasses.replace(DEFAULT_HAND, stiffness_jitter_frac=0.2, friction_jitter_frac=0.3)
    s = TwinSim(hand=hand)
    m, fj = s.model, s._fj
    s.reset(7, HIGH)
    k7, mu7 = m.jnt_stiffness.copy(), m.geom_friction.copy()
    ratio = k7[fj] / k0[fj]
    assert np.all(np.abs(ratio - 1) <= 0.2 + 1e-12) and np.abs(ratio - 1).max() > 0.01
    # Every geom of a finger gets that finger's one factor, sliding friction only.
    for f, gs in zip(hand.fingers, s._finger_geoms):
        r = mu7[gs, 0] / mu0[gs, 0]
        assert np.allclose(r, r[0]) and abs(r[0] - 1) <= 0.3 + 1e-12, f.name
        assert np.array_equal(mu7[gs, 1:], mu0[gs, 1:])
    others = np.setdiff1d(np.arange(m.ngeom), np.concatenate(s._finger_geoms))
    assert np.array_equal(mu7[others], mu0[others])
    # The rest angles are drawn from their own stream: the same as with the variation off.
    plain.reset(7, HIGH)
    assert np.array_equal(s.rest_angles(), plain.rest_angles())
    s.reset(7, HIGH)
    assert np.array_equal(m.jnt_stiffness, k7)
    s.reset(8, HIGH)
    assert not np.array_equal(m.jnt_stiffness, k7)
    s.reset(None, HIGH)  # the nominal hand again
    assert np.array_equal(m.jnt_stiffness, k0) and np.array_equal(m.geom_friction, mu0)


def test_hand_without_variation_is_the_nominal_hand_every_trial():
    """Band maps and sweeps (calibrate_adaptation.py --band, tune_twin.py --sweep-dx-mm) ask
    where a pose itself lands: every per-trial variation of the hand is off, nothing else."""
    import dataclasses

    bare = DEFAULT_HAND.without_variation()
    assert (bare.rest_jitter_rad, bare.stiffness_jitter_frac, bare.friction_jitter_frac) == (
        0.0, 0.0, 0.0)
    h = DEFAULT_HAND
    assert dataclasses.replace(bare, rest_jitter_rad=h.rest_jitter_rad,
                               stiffness_jitter_frac=h.stiffness_jitter_frac,
                               friction_jitter_frac=h.friction_jitter_frac) == h
    s = TwinSim(hand=bare)
    k0, rest0 = s.model.jnt_stiffness.copy(), s.rest_angles().copy()
    for seed in (3, 4):
        s.reset(seed, HIGH)
        assert np.array_equal(s.model.jnt_stiffness, k0)
        assert np.array_equal(s.rest_angles(), rest0)
    varied = TwinSim()
    varied.reset(3, HIGH)
    assert not np.array_equal(varied.rest_angles(), rest0)


def test_receptor_layout_follows_channel_map(sim):
    lay = receptor_layout()
    assert [s["name"] for s in lay] == list(CHANNEL_MAP)
    for s in lay:
        assert sim.model.site(f"rx_{s['name']}") is not None
        if ".joint" in s["name"]:
            assert s["joint"] is not None and s["bend_sign"] in (1, -1)
        else:
            assert s["joint"] is None
    assert sim.receptor_force().shape == (32,)
    assert sim.receptor_bend().shape == (32,)


def test_object_rests_centred_in_recess(sim):
    sim.reset(None, HIGH)
    p = sim.object_pos()
    assert np.hypot(p[0], p[1]) < 1e-4
    assert p[2] == pytest.approx(object_rest_z(sim.obj), abs=1e-3)


@pytest.mark.parametrize("spec", ["box:40x40x50:40", "cylinder:40x60:30", "sphere:70"])
def test_other_objects_compile_and_settle(spec):
    obj = ObjectSpec.parse(spec)
    s = TwinSim(obj)
    s.reset(None, HIGH)
    s.advance_to(0.3)
    p = s.object_pos()
    assert np.hypot(p[0], p[1]) < 2e-3
    assert abs(p[2] - object_rest_z(obj)) < 3e-3
    assert f'name="obj" type="{obj.shape}"' in build_mjcf(obj)


def test_pose_joint_conversion_round_trips():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = np.concatenate([rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.8, 0.8, 3)])
        back = joints_to_pose(pose_to_joints(pose))
        assert np.allclose(back, pose, atol=1e-9)


def test_wrist_tracks_a_segment(sim):
    sim.reset(None, HIGH)
    target = HIGH + np.array([0.03, -0.02, -0.04, 0.0, 0.1, 0.05])
    sim.set_wrist_segment(pose_to_joints(target), 1.0)
    sim.advance_to(0.5)
    mid = sim.wrist_pose()
    assert np.allclose(mid[:3], (HIGH[:3] + target[:3]) / 2, atol=5e-4)
    sim.advance_to(1.3)
    got = sim.wrist_pose()
    assert np.allclose(got[:3], target[:3], atol=2e-4)
    assert np.allclose(got[3:], target[3:], atol=math.radians(0.1))


def test_info_probe_reads_whichever_hand_variation_is_on(monkeypatch):
    """benchmarks/info_probe.py's "true conditions" are the twin's own per-trial draws: the rest
    offsets and the stiffness factors with the committed twin, either alone when only it is on,
    and nothing when neither is."""
    import dataclasses
    import importlib.util
    from pathlib import Path

    import teachtool.rig.twin.scene as scene
    from teachtool.rig.twin.sim import load_jitter, posture_jitter

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "info_probe.py"
    spec = importlib.util.spec_from_file_location("info_probe_under_test", path)
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    seeds = np.array([3, 4, 5])
    cols, names = probe.posture(seeds)
    assert cols.shape == (3, 16) and names[0] == "thumb0 rest offset"
    assert names[8] == "thumb0 stiffness"
    assert np.array_equal(cols[1, :8], posture_jitter(4, DEFAULT_HAND))
    assert np.array_equal(cols[1, 8:], load_jitter(4, DEFAULT_HAND)[0])
    hand = dataclasses.replace(DEFAULT_HAND, rest_jitter_rad=0.0, stiffness_jitter_frac=0.1)
    monkeypatch.setattr(scene, "DEFAULT_HAND", hand)
    cols, names = probe.posture(seeds)
    assert names == [f"{f.name}{j} stiffness" for f in hand.fingers for j in range(f.n_joints)]
    assert np.array_equal(cols[2], load_jitter(5, hand)[0])
    monkeypatch.setattr(scene, "DEFAULT_HAND", dataclasses.replace(hand,
                                                                   stiffness_jitter_frac=0.0))
    assert probe.posture(seeds)[0].shape == (3, 0)
