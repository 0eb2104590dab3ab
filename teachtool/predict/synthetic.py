"""Synthetic labelled skin sequences for tests and benchmarks of the predictor (no twin needed).
numpy only. Not a skin model: just enough structure that the task is learnable but not trivial.

Every trial: 32 channels resting near 6500 ADC counts with a per-trial temperature offset
(hundreds of counts, common to all channels, plus a per-channel part), a slow linear drift and a
few counts of noise; the index finger touches the object at ~3 s. Then, by outcome:

* ``S1`` success: the thumb closes on the object at ~6 s and both stay loaded until ~16 s.
* ``F1`` trapped under the index and ejected: the index load keeps building from ~5 s and
  collapses at ~8 s; the thumb barely touches.
* ``F2`` dropped after lift: like a success until ~10 s, then both fingers unload.
* ``F4`` missed (session schema 2; F3 is the shift): hardly any contact.

Amplitudes and times vary per trial, so short prefixes (before ~6 s) are genuinely ambiguous.
"""

from __future__ import annotations

import numpy as np

from teachtool.predict.dataset import LabelledSequence

DEFAULT_MIX = {"S1": 0.45, "F1": 0.35, "F2": 0.15, "F4": 0.05}

_THUMB = np.arange(0, 10)
_INDEX = np.arange(10, 20)
_SIGN = np.array([1, 1, -1, 1, 1, -1, 1, 1, 1, -1], dtype=float)


def _ramp(t: np.ndarray, t0: float, width: float) -> np.ndarray:
    return np.clip((t - t0) / width, 0.0, 1.0)


def synthetic_sequence(label: str, rng: np.random.Generator, duration_s: float = 19.0,
                       rate_hz: float = 10.0, nan_rows: int = 0,
                       name: str = "") -> LabelledSequence:
    """One synthetic trial with outcome ``label``; ``nan_rows`` leading rows carry no skin."""
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz + rng.normal(0, 0.002, n)
    t[0] = 0.0
    skin = 6500.0 + rng.normal(0, 40, 32)[None, :] + rng.normal(0, 200)
    skin = skin + (rng.normal(0, 1.5) + rng.normal(0, 0.5, 32))[None, :] * t[:, None]
    sig = np.zeros((n, 32))
    # a receptor is squeezed or stretched by a given contact (fixed sign per channel), by an
    # amount that varies from trial to trial
    gain_i = rng.uniform(0.6, 1.4, 10) * _SIGN
    gain_t = rng.uniform(0.6, 1.4, 10) * _SIGN[::-1]
    t_touch = 3.0 + rng.normal(0, 0.4)
    a_touch = rng.uniform(40, 120)
    index = a_touch * _ramp(t, t_touch, 1.0)
    thumb = np.zeros(n)
    lab = label.upper()
    if lab.startswith("S"):
        t_th = 6.0 + rng.normal(0, 0.6)
        thumb = rng.uniform(60, 140) * _ramp(t, t_th, 1.0) * (1 - _ramp(t, 16.0, 0.5))
        index = index * (1 - _ramp(t, 16.0, 0.5))
    elif lab == "F1":
        t_b = 5.0 + rng.normal(0, 0.5)
        t_e = t_b + rng.uniform(2.0, 4.0)
        index = index + rng.uniform(80, 200) * _ramp(t, t_b, t_e - t_b)
        index = index * (1 - _ramp(t, t_e, 0.3))
        thumb = rng.uniform(0, 30) * _ramp(t, 6.0, 1.0) * (1 - _ramp(t, t_e, 0.3))
    elif lab == "F2":
        t_th = 6.0 + rng.normal(0, 0.6)
        t_d = 10.0 + rng.normal(0, 0.8)
        thumb = rng.uniform(40, 100) * _ramp(t, t_th, 1.0) * (1 - _ramp(t, t_d, 0.5))
        index = index * (1 - _ramp(t, t_d, 0.5))
    else:
        index = index * rng.uniform(0.0, 0.25)
    sig[:, _INDEX] = index[:, None] * gain_i[None, :]
    sig[:, _THUMB] = thumb[:, None] * gain_t[None, :]
    sig[:, 30] = 0.3 * thumb
    skin = np.round(skin + sig + rng.normal(0, 3, (n, 32)))
    if nan_rows:
        skin[:nan_rows] = np.nan
    return LabelledSequence(skin, t, lab, name)


def synthetic_dataset(n: int, seed: int = 0, mix: dict[str, float] | None = None,
                      duration_s: float = 19.0, nan_fraction: float = 0.0
                      ) -> list[LabelledSequence]:
    """``n`` synthetic trials with labels drawn from ``mix`` (code -> probability); a fraction
    ``nan_fraction`` of them start with a few rows without skin."""
    mix = mix or DEFAULT_MIX
    rng = np.random.default_rng(seed)
    codes = list(mix)
    p = np.array([mix[c] for c in codes], dtype=float)
    labels = rng.choice(codes, size=n, p=p / p.sum())
    out = []
    for i, lab in enumerate(labels):
        nan_rows = int(rng.integers(1, 8)) if rng.random() < nan_fraction else 0
        out.append(synthetic_sequence(str(lab), rng, duration_s, nan_rows=nan_rows,
                                      name=f"synthetic/{i:04d}"))
    return out
