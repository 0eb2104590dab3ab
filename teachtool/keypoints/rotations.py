"""Rotations and interpolation between keypoints: unit quaternions with continuous signs, slerp
on the shortest arc, geodesic angles, and rotation vectors unwrapped so a path through 180
degrees does not jump (what the replay streams to the arm)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from teachtool.errors import UserError
from teachtool.keypoints.editing import validate_indices
from teachtool.keypoints.model import _check_inputs


def quaternions(rotvec: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w) of (N, 3) rotation vectors, signs made continuous
    (q and -q are the same rotation; flipping keeps neighbours on the same hemisphere)."""
    q = Rotation.from_rotvec(np.asarray(rotvec, dtype=float).reshape(-1, 3)).as_quat()
    if len(q) > 1:
        flip = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
        sign = np.concatenate([[1.0], np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)])
        q = q * sign[:, None]
    return q


def slerp(qa: np.ndarray, qb: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(M, 4) quaternions on the shortest arc from ``qa`` to ``qb`` at fractions ``s`` (M,)."""
    s = np.asarray(s, dtype=float)
    d = float(np.dot(qa, qb))
    if d < 0.0:
        qb, d = -qb, -d
    if d > 0.9999995:  # nearly the same rotation: normalised lerp is exact to float precision
        q = qa[None, :] * (1.0 - s)[:, None] + qb[None, :] * s[:, None]
    else:
        om = math.acos(d)
        so = math.sin(om)
        q = (np.sin((1.0 - s) * om)[:, None] * qa + np.sin(s * om)[:, None] * qb) / so
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def angle_between(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) between rows of two quaternion arrays (..., 4)."""
    # |qa - qb| = 2 sin(theta / 4) on the same hemisphere: accurate for small angles, where
    # 2 acos(|qa . qb|) loses half the float digits.
    sign = np.where(np.sum(qa * qb, axis=-1) < 0, -1.0, 1.0)[..., None]
    chord = np.linalg.norm(qa - sign * qb, axis=-1)
    return 4.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0))


def unwrap_rotvec(rv: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Rotation vectors (N, 3), each chosen among its equivalents (rv and rv - 2*pi*rv/|rv|) to be
    closest to the previous one, so that a path through 180 degrees does not jump in
    rotation-vector space (a UR controller interpolating component-wise would spin). ``start``
    replaces the first vector (continuity then starts from it). Returns a copy."""
    rv = np.array(rv, dtype=float)
    if start is not None:
        rv[0] = start
    for i in range(1, len(rv)):
        a = np.linalg.norm(rv[i])
        if a < 1e-9:
            continue
        alt = rv[i] * (1.0 - 2.0 * math.pi / a)
        if np.linalg.norm(alt - rv[i - 1]) < np.linalg.norm(rv[i] - rv[i - 1]):
            rv[i] = alt
    return rv


def continuous_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors of quaternions (N, 4), unwrapped (``unwrap_rotvec``)."""
    return unwrap_rotvec(Rotation.from_quat(q).as_rotvec())


# --------------------------------------------------------------------------- interpolation


def _fractions(t: np.ndarray, a: int, b: int) -> np.ndarray:
    dt = t[b] - t[a]
    if dt > 0:
        return (t[a:b + 1] - t[a]) / dt
    return np.linspace(0.0, 1.0, b - a + 1)  # repeated timestamps: fall back to sample count


def interpolate(t_s, pose, indices: Sequence[int]) -> np.ndarray:
    """Poses (M, 6) at samples ``indices[0]..indices[-1]`` by interpolating between the
    demonstration's poses at the keypoints (see ``interpolate_between``)."""
    t, p, _ = _check_inputs(t_s, pose)
    idx = validate_indices(indices, len(t), require_ends=False)
    return interpolate_between(t, idx, p[idx])


def interpolate_between(t_s, indices: Sequence[int], keypoint_poses) -> np.ndarray:
    """Poses (M, 6) at the sample times ``t_s[indices[0]..indices[-1]]`` passing through
    ``keypoint_poses`` (K, 6) at the keypoints: position linearly in time, rotation by slerp on
    the shortest arc (rotation vectors are not linear: a path through 180 degrees flips sign).
    Rotation vectors come out continuous from sample to sample."""
    t = np.asarray(t_s, dtype=float).reshape(-1)
    idx = validate_indices(indices, len(t), require_ends=False)
    kp = np.asarray(keypoint_poses, dtype=float)
    if kp.shape != (len(idx), 6):
        raise UserError(f"keypoint poses must have shape ({len(idx)}, 6), got {kp.shape}")
    q = Rotation.from_rotvec(kp[:, 3:]).as_quat()
    pos_out, q_out = [], []
    for j, (a, b) in enumerate(zip(idx[:-1], idx[1:])):
        s = _fractions(t, a, b)
        pos = kp[j, :3] + s[:, None] * (kp[j + 1, :3] - kp[j, :3])
        qq = slerp(q[j], q[j + 1], s)
        keep = slice(0, None) if not pos_out else slice(1, None)
        pos_out.append(pos[keep])
        q_out.append(qq[keep])
    if not pos_out:  # a single keypoint
        return kp[:1].copy()
    out = np.hstack([np.concatenate(pos_out), continuous_rotvec(np.concatenate(q_out))])
    # Keep the keypoints' own rotation vector at the first sample (continuity starts there).
    if np.linalg.norm(out[0, 3:] - kp[0, 3:]) > 1e-9:
        out[:, 3:] = unwrap_rotvec(out[:, 3:], start=kp[0, 3:])
    return out
