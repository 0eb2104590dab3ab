"""Registering a real recording's frames onto the twin's world (``teachtool register-twin``).

A real demonstration is recorded in the real UR5's base frame, and the real cell's object sits
somewhere in that frame; the twin's world has its object at the origin and a ±0.40 m workspace.
The real cell's object position is not recorded in the lab's files, so the twin cannot know it.
The registration here is an ASSUMPTION standing in for the cell's measured object position:
at one sample of the demonstration (the contact sample), the real hand is taken to be exactly
where the twin's nominal demonstration has its hand at its 'contact' keypoint
(``teachtool.rig.twin.demo.DemoPlan``), position and orientation.

The mapping of a recorded pose P (4x4, tool in base) to the twin's world is
``W @ P @ C`` with

- ``W`` (4x4), the rigid transform from the recording's base frame to the twin's world: a
  rotation about the vertical by ``yaw_rad`` and a translation. It keeps the vertical, so the
  recording's lifts stay lifts and its table stays level (a general rotation would tip gravity:
  on test_1650898122 aligning the tool axes with a base rotation alone tips the real vertical by
  112°, which would put the lift below the table);
- ``C`` (3x3 rotation), the change of tool-frame convention: the lab's tool frame (flange plus
  the hand's mount, unknown) to the twin's (x towards the fingertips, z dorsal). It rotates the
  tool about its own origin, so it moves no position.

``yaw_rad`` is the yaw that makes ``C`` the smallest rotation (the tool axes at contact need the
least change); then ``C`` and the translation make the contact pose match the twin's exactly.
Both are constants over the demonstration, so every speed and acceleration of the recording is
kept (the safety checks see the same motion, moved).

Only the twin applies it (``replay.plan_inputs_from_session(..., on_twin=True)``); a real rig
replays the recorded base-frame poses as they are.

Core module: numpy and scipy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachtool.errors import FileFormatError, UserError

#: session.toml table holding the registration.
META_KEY = "twin_registration"


@dataclass(frozen=True)
class Registration:
    """Recording base frame -> twin world (``world_from_base``, 4x4, m) and the tool-frame
    change (``tool_rotation``, 3x3), chosen at demo.csv sample ``at_sample`` (``how`` says why
    that sample)."""

    world_from_base: np.ndarray
    tool_rotation: np.ndarray
    at_sample: int
    how: str
    yaw_rad: float
    twin_contact_pose: np.ndarray

    def apply(self, poses) -> np.ndarray:
        """(N, 6) recorded UR poses (m, rotation vectors in rad) -> (N, 6) twin-world poses."""
        from scipy.spatial.transform import Rotation

        from teachtool.keypoints import unwrap_rotvec

        p = np.asarray(poses, dtype=float).reshape(-1, 6)
        R = self.world_from_base[:3, :3]
        out = np.empty_like(p)
        out[:, :3] = p[:, :3] @ R.T + self.world_from_base[:3, 3]
        rot = (Rotation.from_matrix(R) * Rotation.from_rotvec(p[:, 3:])
               * Rotation.from_matrix(self.tool_rotation))
        # Continuous rotation vectors (a UR vector near pi flips sign from sample to sample).
        out[:, 3:] = unwrap_rotvec(rot.as_rotvec())
        return out

    def to_meta(self) -> dict:
        return {
            "world_from_base": [[float(v) for v in row] for row in self.world_from_base],
            "tool_rotation": [[float(v) for v in row] for row in self.tool_rotation],
            "at_sample": int(self.at_sample),
            "how": self.how,
            "yaw_deg": float(np.degrees(self.yaw_rad)),
            "twin_contact_pose": [float(v) for v in self.twin_contact_pose],
            "note": ("assumed, not measured: the demo's pose at at_sample is taken to be the "
                     "twin's nominal contact pose; applied on the twin only"),
        }


def from_meta(meta: dict, path) -> Registration | None:
    """The session's registration (None when it has none). A malformed table is a
    FileFormatError naming the field."""
    t = meta.get(META_KEY)
    if t is None:
        return None
    field = f"{META_KEY}."
    if not isinstance(t, dict):
        raise FileFormatError(path, f"{META_KEY} must be a table", column=META_KEY)

    def matrix(key, shape):
        try:
            m = np.asarray(t[key], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise FileFormatError(path, f"{field}{key} missing or not numbers",
                                  column=field + key) from None
        if m.shape != shape or not np.all(np.isfinite(m)):
            raise FileFormatError(path, f"{field}{key} must be {shape[0]}x{shape[1]} finite "
                                  f"numbers", column=field + key)
        return m

    W = matrix("world_from_base", (4, 4))
    C = matrix("tool_rotation", (3, 3))
    for key, R in (("world_from_base", W[:3, :3]), ("tool_rotation", C)):
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise FileFormatError(path, f"{field}{key}: not a rotation", column=field + key)
    if not np.allclose(W[3], [0, 0, 0, 1]):
        raise FileFormatError(path, f"{field}world_from_base: last row must be 0 0 0 1",
                              column=field + "world_from_base")
    at = t.get("at_sample")
    if not isinstance(at, int) or isinstance(at, bool) or at < 0:
        raise FileFormatError(path, f"{field}at_sample must be a sample index",
                              column=field + "at_sample")
    pose = t.get("twin_contact_pose", [0.0] * 6)
    return Registration(world_from_base=W, tool_rotation=C, at_sample=at,
                        how=str(t.get("how", "")),
                        yaw_rad=float(np.arctan2(W[1, 0], W[0, 0])),
                        twin_contact_pose=np.asarray(pose, dtype=float))


def contact_sample(skin) -> tuple[int, str]:
    """The demo.csv sample to register at by default, and why: the sample of peak summed skin
    activity (sum over channels of |counts - the channel's resting median|, the resting median
    over the first 10 samples with skin), the deepest press, as the twin's 'contact' keypoint
    is the end of its pressing. Rows without skin are skipped."""
    sk = np.asarray(skin, dtype=float)
    ok = np.all(np.isfinite(sk), axis=1) if sk.size else np.zeros(0, bool)
    if not ok.any():
        raise UserError("the demonstration has no skin values to find the contact in: give "
                        "--at SAMPLE")
    rest = np.median(sk[ok][:10], axis=0)
    act = np.full(len(sk), -np.inf)
    act[ok] = np.abs(sk[ok] - rest).sum(axis=1)
    i = int(np.argmax(act))
    return i, (f"peak summed skin activity ({act[i]:.0f} counts above the resting level of the "
               "first 10 samples with skin)")


def _yaw(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def estimate(demo_pose, at: int, twin_contact_pose, how: str) -> Registration:
    """The registration mapping ``demo_pose[at]`` onto ``twin_contact_pose`` (both UR poses)."""
    from scipy.spatial.transform import Rotation

    p = np.asarray(demo_pose, dtype=float)
    if not 0 <= at < len(p):
        raise UserError(f"--at {at}: the demonstration has samples 0..{len(p) - 1}")
    if not np.all(np.isfinite(p[at])):
        raise UserError(f"--at {at}: the demonstration's pose there is not finite")
    Rd = Rotation.from_rotvec(p[at, 3:]).as_matrix()
    Rt = Rotation.from_rotvec(np.asarray(twin_contact_pose[3:], float)).as_matrix()

    def tool_change(a):
        return (_yaw(a) @ Rd).T @ Rt

    def angle(a):
        return float(np.arccos(np.clip((np.trace(tool_change(a)) - 1) / 2, -1, 1)))

    # The angle is smooth and periodic in the yaw: a 1° grid, then a golden-section refinement.
    grid = np.radians(np.arange(-180.0, 180.0, 1.0))
    a0 = float(grid[int(np.argmin([angle(a) for a in grid]))])
    lo, hi = a0 - np.radians(1.0), a0 + np.radians(1.0)
    g = (np.sqrt(5) - 1) / 2
    for _ in range(60):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        lo, hi = (lo, m2) if angle(m1) < angle(m2) else (m1, hi)
    yaw = float((lo + hi) / 2)
    yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
    W = np.eye(4)
    W[:3, :3] = _yaw(yaw)
    W[:3, 3] = np.asarray(twin_contact_pose[:3], float) - W[:3, :3] @ p[at, :3]
    return Registration(world_from_base=W, tool_rotation=tool_change(yaw), at_sample=int(at),
                        how=how, yaw_rad=yaw,
                        twin_contact_pose=np.asarray(twin_contact_pose, dtype=float))
