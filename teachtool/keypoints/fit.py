"""How well keypoints fit the demonstration: the batched segment errors every selection step
asks for (``_Track``) and the per-sample interpolation error, position (m) and geodesic angle."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from teachtool.keypoints.editing import validate_indices
from teachtool.keypoints.model import _check_inputs
from teachtool.keypoints.rotations import angle_between, quaternions


def interpolation_error(t_s, pose, indices: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample error of interpolating between keypoints, over samples
    ``indices[0]..indices[-1]``: (position error metres (M,), rotation error radians (M,),
    geodesic angle)."""
    t, p, _ = _check_inputs(t_s, pose)
    idx = validate_indices(indices, len(t), require_ends=False)
    return _errors_of(_Track(t, p[:, :3], quaternions(p[:, 3:]), 1.0, 1.0), idx)


def max_error(t_s, pose, indices) -> tuple[float, float]:
    """(max position error mm, max rotation error degrees) of interpolating between keypoints."""
    pe, re = interpolation_error(t_s, pose, indices)
    return float(pe.max() * 1000.0), float(np.degrees(re.max()))


class _Track:
    """The demonstration prepared for batched segment errors. Every segment question (the worst
    sample of many segments, their squared errors, the error a split leaves) is answered for all
    segments in one vectorised pass: a Python loop per segment would cost ~30 µs each, and a
    10-minute demonstration needs a thousand keypoints at 2 mm."""

    def __init__(self, t, pos, q, tol_m: float, tol_rad: float):
        self.t, self.pos, self.q = t, pos, q
        self.tol_m, self.tol_rad = tol_m, tol_rad

    def batch(self, a, b, max_samples: int | None = None):
        """Errors of segments a[k]..b[k] (a < b; they may overlap).

        Returns (emax (S,) worst normalised error, argmax (S,) its sample, sse (S,) sum of
        squared normalised errors, flat) where flat = (starts, samp, perr m, rerr rad) over the
        evaluated samples, segment k occupying flat[starts[k]:starts[k] + its count]. With
        ``max_samples`` each segment is evaluated at no more than that many evenly spread samples
        (its sse scaled to the full length): for ranking splits, never for tolerance checks."""
        a = np.asarray(a, dtype=int).reshape(-1)
        b = np.asarray(b, dtype=int).reshape(-1)
        S = len(a)
        if S == 0:
            z = np.zeros(0)
            return z, np.zeros(0, dtype=int), z, (np.zeros(0, dtype=int), np.zeros(0, dtype=int),
                                                   z, z)
        t, pos, q = self.t, self.pos, self.q
        L = b - a + 1
        M = np.minimum(L, max_samples) if max_samples else L
        starts = np.concatenate([[0], np.cumsum(M)[:-1]])
        T = int(M.sum())
        seg = np.repeat(np.arange(S), M)
        kk = np.arange(T) - starts[seg]
        if max_samples:
            off = np.rint(kk * (L[seg] - 1) / np.maximum(M[seg] - 1, 1)).astype(int)
        else:
            off = kk
        samp = a[seg] + off
        dt = t[b] - t[a]
        timed = dt > 0
        s = np.where(timed[seg], (t[samp] - t[a][seg]) / np.where(timed, dt, 1.0)[seg],
                     off / np.maximum(L - 1, 1)[seg])  # repeated timestamps: by sample count
        pa, pb = pos[a], pos[b]
        lin = pa[seg] + s[:, None] * (pb - pa)[seg]
        perr = np.linalg.norm(lin - pos[samp], axis=1)
        qa, qb = q[a], q[b].copy()
        d = np.einsum("ij,ij->i", qa, qb)
        qb[d < 0] *= -1.0
        om = np.arccos(np.clip(np.abs(d), 0.0, 1.0))
        so = np.sin(om)
        near = so < 1e-6  # the same rotation: normalised lerp is exact
        oms, sos, nears = om[seg], np.where(near, 1.0, so)[seg], near[seg]
        w1 = np.where(nears, 1.0 - s, np.sin((1.0 - s) * oms) / sos)
        w2 = np.where(nears, s, np.sin(s * oms) / sos)
        qi = w1[:, None] * qa[seg] + w2[:, None] * qb[seg]
        qi /= np.linalg.norm(qi, axis=1, keepdims=True)
        rerr = angle_between(qi, q[samp])
        en_p, en_r = perr / self.tol_m, rerr / self.tol_rad
        e = np.maximum(en_p, en_r)
        emax = np.maximum.reduceat(e, starts)
        sse = np.add.reduceat(en_p ** 2 + en_r ** 2, starts) * (L / M)
        hit = np.flatnonzero(e >= emax[seg])
        first = hit[np.searchsorted(seg[hit], np.arange(S))]
        return emax, samp[first], sse, (starts, samp, perr, rerr)


def _segments_of(idx: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(idx, dtype=int)
    return arr[:-1], arr[1:]


def _errors_of(trk: _Track, idx: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample (position m, rotation rad) errors over samples idx[0]..idx[-1]."""
    A, B = _segments_of(idx)
    pe = np.zeros(int(idx[-1]) - int(idx[0]) + 1)
    re = np.zeros_like(pe)
    if len(A):
        _, _, _, (_, samp, perr, rerr) = trk.batch(A, B)
        np.maximum.at(pe, samp - idx[0], perr)
        np.maximum.at(re, samp - idx[0], rerr)
    return pe, re
