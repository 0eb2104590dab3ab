"""The assumed frame registration of a real recording onto the twin's world
(``teachtool.twin_registration``): it maps the chosen sample's pose onto the twin's contact pose
exactly, keeps the vertical, keeps every speed, and a malformed session.toml table is refused
naming the field."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teachtool import twin_registration as tr
from teachtool.errors import FileFormatError, UserError

TWIN_CONTACT = np.array([-0.1205, 0.0, 0.1144, 0.0, 0.0, 0.0])


def demo_poses(seed: int, n: int = 60) -> np.ndarray:
    """A smooth random wrist path in some robot base frame, far from the twin's origin."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)[:, None]
    pos = np.array([-0.45, -0.40, 0.25]) + 0.1 * np.sin(3 * t + rng.normal(size=3))
    r0 = Rotation.from_rotvec(rng.normal(size=3))
    rot = Rotation.from_rotvec(0.8 * t * rng.normal(size=3)) * r0
    return np.hstack([pos, rot.as_rotvec()])


def speeds(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = Rotation.from_rotvec(p[:, 3:])
    return np.linalg.norm(np.diff(p[:, :3], axis=0), axis=1), (r[1:] * r[:-1].inv()).magnitude()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contact_pose_lands_on_the_twin_and_motion_is_kept(seed):
    p = demo_poses(seed)
    reg = tr.estimate(p, 25, TWIN_CONTACT, "test")
    q = reg.apply(p)
    assert np.allclose(q[25, :3], TWIN_CONTACT[:3], atol=1e-9)
    miss = Rotation.from_rotvec(q[25, 3:]).inv() * Rotation.from_rotvec(TWIN_CONTACT[3:])
    assert miss.magnitude() < 1e-6
    # the vertical stays the vertical: lifts stay lifts
    W = reg.world_from_base
    assert np.allclose(W[2, :3], [0, 0, 1]) and np.allclose(W[:3, 2], [0, 0, 1])
    assert np.allclose(np.diff(q[:, 2]), np.diff(p[:, 2]))
    for a, b in zip(speeds(p), speeds(q)):
        assert np.allclose(a, b, atol=1e-9)


def test_the_yaw_makes_the_tool_change_smallest():
    p = demo_poses(4)
    reg = tr.estimate(p, 10, TWIN_CONTACT, "test")

    def tool_angle(yaw):
        c, s = np.cos(yaw), np.sin(yaw)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        C = (Rz @ Rotation.from_rotvec(p[10, 3:]).as_matrix()).T
        return Rotation.from_matrix(C).magnitude()

    best = tool_angle(reg.yaw_rad)
    assert all(tool_angle(reg.yaw_rad + d) > best for d in (-0.05, 0.05, 1.0, -2.0))


def test_a_recording_already_in_the_twin_convention_needs_no_tool_change():
    # base frame = twin world turned by 30° about z and moved: the tool change is the identity
    yaw = np.radians(30.0)
    Rz = Rotation.from_euler("z", -yaw)
    q = np.array([TWIN_CONTACT + [0.01 * i, 0, 0.002 * i, 0, 0, 0.01 * i] for i in range(5)])
    p = np.hstack([Rz.apply(q[:, :3]) + [0.3, -0.5, 0.1],
                   (Rz * Rotation.from_rotvec(q[:, 3:])).as_rotvec()])
    reg = tr.estimate(p, 0, TWIN_CONTACT, "test")
    assert np.allclose(reg.tool_rotation, np.eye(3), atol=1e-6)
    assert np.isclose(reg.yaw_rad, yaw, atol=1e-6)
    assert np.allclose(reg.apply(p), q, atol=1e-9)


def test_meta_round_trip_and_bad_fields(tmp_path):
    reg = tr.estimate(demo_poses(5), 7, TWIN_CONTACT, "peak")
    meta = {tr.META_KEY: reg.to_meta()}
    back = tr.from_meta(meta, tmp_path / "session.toml")
    assert back.at_sample == 7 and back.how == "peak"
    assert np.allclose(back.apply(demo_poses(5)), reg.apply(demo_poses(5)))
    assert tr.from_meta({}, tmp_path / "session.toml") is None
    bad = reg.to_meta()
    bad["world_from_base"] = [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    with pytest.raises(FileFormatError, match=r"twin_registration\.world_from_base: not a rot"):
        tr.from_meta({tr.META_KEY: bad}, tmp_path / "session.toml")
    bad = reg.to_meta()
    bad["tool_rotation"] = [[1, 0], [0, 1]]
    with pytest.raises(FileFormatError, match=r"twin_registration\.tool_rotation must be 3x3"):
        tr.from_meta({tr.META_KEY: bad}, tmp_path / "session.toml")
    bad = reg.to_meta()
    bad["at_sample"] = -1
    with pytest.raises(FileFormatError, match=r"twin_registration\.at_sample"):
        tr.from_meta({tr.META_KEY: bad}, tmp_path / "session.toml")


def test_contact_sample_is_the_peak_of_summed_activity_skipping_rows_without_skin():
    rng = np.random.default_rng(3)
    skin = 6500 + rng.normal(0, 3, (40, 32))
    skin[:5] = np.nan  # the sensor stream had not started
    skin[22, 4] += 200
    skin[23, 4] += 120
    i, how = tr.contact_sample(skin)
    assert i == 22 and "peak summed skin activity" in how
    with pytest.raises(UserError, match="--at"):
        tr.contact_sample(np.full((5, 32), np.nan))


def test_at_outside_the_demonstration_is_a_user_error():
    with pytest.raises(UserError, match=r"--at 60: the demonstration has samples 0\.\.59"):
        tr.estimate(demo_poses(0), 60, TWIN_CONTACT, "test")
