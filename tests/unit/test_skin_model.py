"""Tests of the twin's barometric skin model (teachtool/rig/twin/skin_model.py).

The real-data figures used when ``../shared/data/sensing_hand`` is absent were measured from
``test_1650898122_data.csv`` by ``benchmarks/calibrate_skin.py``; tests that read the files
themselves skip when they are absent.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachtool.rig.twin.skin_model import (
    SkinModel,
    SkinParams,
    drift_rates_counts_per_s,
    kinds_from_channel_map,
    rest_noise_counts,
)
from teachtool.types import CHANNEL_MAP, N_CHANNELS

from fakes import REAL_DATA

DATA = REAL_DATA
#: Real figures (April 2022 recording, first 3.3 s at rest): median sample-to-sample noise.
REAL_REST_NOISE_COUNTS = 3.7
KINDS = np.array(kinds_from_channel_map())
TIP, JOINT, PALM = KINDS == "tip", KINDS == "joint", KINDS == "palm"
Z = np.zeros(N_CHANNELS)


def run(model: SkinModel, force, bend, t0: float = 0.0) -> np.ndarray:
    """Step ``model`` through (frames, 32) force and bend arrays at 10 Hz; (frames, 32) floats."""
    force = np.asarray(force, dtype=float)
    bend = np.asarray(bend, dtype=float)
    return np.array([model.step(f, b, t0 + i / 10.0)
                     for i, (f, b) in enumerate(zip(force, bend))], dtype=float)


def rest(seed: int, n: int, **kw) -> np.ndarray:
    return run(SkinModel(seed, **kw), np.zeros((n, N_CHANNELS)), np.zeros((n, N_CHANNELS)))


def response(force_n: float, where: np.ndarray, seed: int = 3) -> np.ndarray:
    """Counts above rest per channel after a 1 s step of force on ``where``: same seed with and
    without the step, so the noise cancels."""
    n = 30
    f = np.zeros((n, N_CHANNELS))
    f[20:, where] = force_n
    on = run(SkinModel(seed), f, np.zeros_like(f))
    off = run(SkinModel(seed), np.zeros_like(f), np.zeros_like(f))
    return (on[25:] - off[25:]).mean(axis=0)


def response_bend(bend_rad: np.ndarray, seed: int = 3,
                  params: SkinParams | None = None) -> np.ndarray:
    """Counts above rest per channel after a 1 s step of (32,) bending, noise cancelled."""
    n = 30
    b = np.zeros((n, N_CHANNELS))
    b[20:] = bend_rad
    on = run(SkinModel(seed, params=params), np.zeros_like(b), b)
    off = run(SkinModel(seed, params=params), np.zeros_like(b), np.zeros_like(b))
    return (on[25:] - off[25:]).mean(axis=0)


def load_real(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, pose, skin = [], [], []
    for line in (DATA / name).read_text().splitlines()[1:]:
        vals = [v for v in line.strip().split(",") if v]
        if len(vals) >= 14 + N_CHANNELS:
            t.append(float(vals[1]))
            pose.append([float(v) for v in vals[2:8]])
            skin.append([float(v) for v in vals[14:14 + N_CHANNELS]])
    return np.array(t), np.array(pose), np.array(skin)


# --- output format ------------------------------------------------------------------------------

def test_output_dtype_shape_and_range():
    m = SkinModel(0)
    out = m.step(Z, Z, 0.0)
    assert out.dtype == np.int64 and out.shape == (N_CHANNELS,)
    assert np.all((out >= 0) & (out <= 65535))
    # A huge force stays inside the ADC range.
    big = m.step(np.full(N_CHANNELS, 1e6), np.full(N_CHANNELS, 10.0), 0.1)
    assert big.dtype == np.int64 and np.all((big >= 0) & (big <= 65535))


def test_saturation_at_adc_limits():
    p = SkinParams(adc_min_counts=6450, adc_max_counts=6600)
    m = SkinModel(0, params=p)
    hi = m.step(np.full(N_CHANNELS, 50.0), Z, 0.0)
    assert np.all(hi == 6600), "a hard press must read the ADC maximum on every channel"
    lo = SkinModel(0, params=p, temperature_c=-150.0).step(Z, Z, 0.0)
    assert np.all(lo == 6450)


def test_chamber_collapse_saturates_response():
    r1 = response(1.6, TIP)[TIP]
    r20 = response(20.0, TIP)[TIP]
    r40 = response(40.0, TIP)[TIP]
    # Beyond the collapse force the reading hardly grows: nowhere near linear.
    assert np.all(r20 < 3.0 * r1)
    assert np.all(np.abs(r40 - r20) < 5.0)


def test_input_validation():
    m = SkinModel(0)
    with pytest.raises(ValueError, match="shape"):
        m.step(np.zeros(31), Z, 0.0)
    with pytest.raises(ValueError, match="finite"):
        m.step(np.full(N_CHANNELS, np.nan), Z, 0.0)
    m.step(Z, Z, 1.0)
    with pytest.raises(ValueError, match="backwards"):
        m.step(Z, Z, 0.5)
    with pytest.raises(ValueError, match="channel_kinds"):
        SkinModel(0, n_channels=8)
    with pytest.raises(ValueError, match="noise_std_counts"):
        SkinParams(noise_std_counts=-1.0)
    # Tiny negative forces from the solver read as no contact.
    a = SkinModel(5).step(np.full(N_CHANNELS, -1e-9), Z, 0.0)
    b = SkinModel(5).step(Z, Z, 0.0)
    assert np.array_equal(a, b)


def test_custom_channel_kinds():
    p = SkinParams(channel_kinds=("tip", "joint", "joint", "palm"), joint_bend_signs=(1, -1))
    m = SkinModel(0, n_channels=4, params=p)
    assert m.step(np.zeros(4), np.zeros(4), 0.0).shape == (4,)
    assert m.bend_gain_counts_per_rad[0] == 0 and m.bend_gain_counts_per_rad[3] == 0
    assert m.bend_gain_counts_per_rad[1] > 0 > m.bend_gain_counts_per_rad[2]


# --- rest statistics ----------------------------------------------------------------------------

def test_rest_level_and_noise_like_real():
    x = rest(1, 250)
    means = x.mean(axis=0)
    assert 6400 <= x.mean() <= 6700
    assert np.all((means > 6350) & (means < 6750))
    assert 5.0 < means.std() < 60.0, "channels rest at a spread of levels, like the real hand"
    noise = np.median(rest_noise_counts(x))
    assert REAL_REST_NOISE_COUNTS / 2 < noise < REAL_REST_NOISE_COUNTS * 2
    # Noise is a few counts: successive frames differ, but not by tens.
    assert np.median(np.abs(np.diff(x, axis=0))) < 10


def test_rest_level_parameter_mimics_other_day():
    x = rest(1, 50, params=SkinParams(rest_level_counts=7815.0))
    assert 7700 < x.mean() < 7930


@pytest.mark.skipif(not DATA.is_dir(), reason=f"real recordings not present at {DATA}")
def test_rest_statistics_against_real_recording():
    t, pose, skin = load_real("test_1650898122_data.csv")
    still = np.linalg.norm(pose[:, :3] - pose[0, :3], axis=1) < 0.002
    n_rest = int(np.argmin(still)) - 2
    real = skin[:n_rest]
    model = rest(2, n_rest)
    assert abs(model.mean() - real.mean()) < 100
    real_noise = np.median(rest_noise_counts(real))
    model_noise = np.median(rest_noise_counts(model))
    assert real_noise / 2 < model_noise < real_noise * 2
    assert real.mean(axis=0).std() / 3 < model.mean(axis=0).std() < real.mean(axis=0).std() * 3


def test_drift_and_wander():
    t = np.arange(600) / 10.0
    x = rest(4, 600)
    slopes = drift_rates_counts_per_s(x, t)
    # Each channel drifts at its own rate, around the configured spread (0.15 counts/s).
    assert 0.03 < np.median(np.abs(slopes)) < 0.5
    # Slow wander: 5 s apart, frames differ more than 0.1 s apart.
    d1 = np.median(np.std(x[1:] - x[:-1], axis=0))
    d50 = np.median(np.std(x[50:] - x[:-50], axis=0))
    assert d50 > 1.15 * d1
    # Without drift and wander, the long-lag difference collapses to the white noise.
    p = SkinParams(wander_std_counts=0.0, drift_rate_std_counts_per_s=0.0, supply_wander_rel=0.0)
    y = run(SkinModel(4, params=p), np.zeros((600, N_CHANNELS)), np.zeros((600, N_CHANNELS)))
    e50 = np.median(np.std(y[50:] - y[:-50], axis=0))
    assert e50 < 1.1 * np.median(np.std(y[1:] - y[:-1], axis=0))


# --- contact responses --------------------------------------------------------------------------

def test_force_step_magnitudes_and_signs():
    hold = response(0.4, TIP)
    assert np.all(hold[TIP] > 10), "squeezing a chamber raises its pressure: counts go up"
    assert 20 < np.median(hold[TIP]) < 200, "a holding contact moves a tip by tens of counts"
    press = response(2.0, JOINT)
    assert np.all(press[JOINT] > 30)
    assert 80 < np.median(press[JOINT]) < 400, "a 1-3 N press moves joints by ~100-300 counts"
    # Untouched receptors stay put (only the noise difference, which cancels here).
    assert np.all(np.abs(press[~JOINT]) < 1e-9)
    # Fingertips are more sensitive to tactile pressure than joint receptors.
    tip1 = response(0.5, TIP)[TIP]
    joint1 = response(0.5, JOINT)[JOINT]
    assert np.median(tip1) > 1.3 * np.median(joint1)
    palm = response(1.0, PALM)[PALM]
    assert np.all(palm > 20)


def test_bending_moves_joint_receptors_both_ways():
    # The twin reports bending as each receptor feels it: flexion is positive on palmar
    # receptors and negative on dorsal ones (TwinSim.receptor_bend).
    felt = np.where(JOINT, np.tile([1.0, -1.0], N_CHANNELS // 2), 0.0)
    r = response_bend(math.radians(10.0) * felt)
    assert np.all(r[TIP] == 0) and np.all(r[PALM] == 0), "tips and palm ignore bending"
    assert np.all(np.sign(r[JOINT]) == felt[JOINT]), "squeezed chambers rise, stretched ones fall"
    assert 10 < np.median(np.abs(r[JOINT])) < 150
    # Bending given on a tip receptor's slot is ignored, whatever its value.
    assert np.all(response_bend(np.where(TIP, 0.3, 0.0)) == 0)


def test_joint_bend_signs_for_raw_flexion():
    p = SkinParams(joint_bend_signs=(1, -1, 1, -1, 1, -1))
    flex = np.where(JOINT, math.radians(10.0), 0.0)
    r = response_bend(flex, params=p)[JOINT]
    names = np.array(CHANNEL_MAP)[JOINT]
    signs = np.array([p.joint_bend_signs[int(n[-1])] for n in names])
    assert np.all(np.sign(r) == signs), "palmar chambers rise, dorsal ones fall under flexion"
    assert np.all(np.sign(response_bend(-flex, params=p)[JOINT]) == -signs), "extension reverses"


# --- hysteresis ---------------------------------------------------------------------------------

def test_loading_and_unloading_paths_differ():
    p = SkinParams(noise_std_counts=0.0, wander_std_counts=0.0, drift_rate_std_counts_per_s=0.0,
                   supply_noise_rel=0.0, supply_wander_rel=0.0)
    up = np.linspace(0.0, 2.0, 11)
    ramp = np.r_[np.zeros(10), up, up[::-1][1:], np.zeros(300)]
    f = np.zeros((len(ramp), N_CHANNELS))
    f[:, JOINT] = ramp[:, None]
    x = run(SkinModel(0, params=p), f, np.zeros_like(f))
    base = x[:10].mean(axis=0)
    j = np.where(JOINT)[0]
    load = x[10:21][:, j] - base[j]          # force 0, 0.2, ..., 2.0 N
    unload = x[20:31][::-1][:, j] - base[j]  # the same forces on the way down
    mid = slice(2, 10)
    assert np.all(unload[mid] >= load[mid]), "the unloading path lies above the loading path"
    assert np.mean(unload[mid] - load[mid]) > 2.0
    # After unloading a residual remains and relaxes over tens of seconds.
    resid_early = (x[31:36][:, j] - base[j]).mean()
    resid_late = (x[-5:][:, j] - base[j]).mean()
    assert resid_early > 3.0
    assert 0 < resid_late < 0.6 * resid_early


def test_bending_play_leaves_offset():
    p = SkinParams(noise_std_counts=0.0, wander_std_counts=0.0, drift_rate_std_counts_per_s=0.0,
                   supply_noise_rel=0.0, supply_wander_rel=0.0)
    b = np.zeros((40, N_CHANNELS))
    b[10:20, JOINT] = math.radians(8.0)
    x = run(SkinModel(0, params=p), np.zeros_like(b), b)
    base = x[:10].mean(axis=0)
    after = x[30:].mean(axis=0) - base
    during = x[15:20].mean(axis=0) - base
    j = JOINT
    # The skin stays displaced on the bone: same sign as during the bend, smaller.
    assert np.all(np.sign(after[j]) == np.sign(during[j]))
    assert np.all(np.abs(after[j]) >= 1.0)
    assert np.all(np.abs(after[j]) < np.abs(during[j]))


# --- temperature --------------------------------------------------------------------------------

def test_temperature_shift_direction_and_amount():
    cold = rest(7, 40, temperature_c=22.0)
    warm = rest(7, 40, temperature_c=27.0)
    p = SkinParams()
    ratio = (27.0 + 273.15) / (22.0 + 273.15)
    # Same seed, same noise: the difference is the ideal-gas scaling of each reading.
    expected = (cold + p.sensor_zero_offset_counts) * (ratio - 1.0)
    assert np.all(warm > cold), "warmer trapped air is at higher pressure: counts rise"
    assert np.all(np.abs((warm - cold) - expected) <= 1.5)
    assert 100 < (warm - cold).mean() < 125  # ~22 counts per kelvin at ~6500 counts
    # The setter applies between steps, and a chamber coupled less shifts less.
    m = SkinModel(7)
    a = m.step(Z, Z, 0.0)
    m.temperature_c = 32.0
    assert m.step(Z, Z, 0.1).mean() > a.mean() + 150
    half = rest(7, 40, temperature_c=27.0, params=SkinParams(thermal_coupling=0.5))
    assert np.allclose((half - cold).mean(), 0.5 * (warm - cold).mean(), atol=2.0)


# --- determinism --------------------------------------------------------------------------------

def test_same_seed_same_counts_and_reset_replays():
    f = np.zeros((30, N_CHANNELS))
    f[10:, TIP] = 0.5
    a = run(SkinModel(11), f, np.zeros_like(f))
    b = run(SkinModel(11), f, np.zeros_like(f))
    assert np.array_equal(a, b)
    m = SkinModel(99)
    run(m, f, np.zeros_like(f))
    m.reset(11)
    c = run(m, f, np.zeros_like(f))
    assert np.array_equal(a, c), "reset(seed) clears the state and replays that seed's trial"
    d = run(SkinModel(12), f, np.zeros_like(f))
    assert not np.array_equal(a, d)
    neg = SkinModel(-3).step(Z, Z, 0.0)
    assert np.array_equal(neg, SkinModel(-3).step(Z, Z, 0.0))


def test_offsets_partly_per_hand_partly_per_trial():
    trials = [SkinModel(s).expected_rest_counts() for s in range(6)]
    pattern = [t - t.mean() for t in trials]
    # Same hand: the per-channel pattern repeats from trial to trial.
    assert np.corrcoef(pattern[0], pattern[1])[0, 1] > 0.8
    # ...but the levels move a little per trial.
    assert not np.allclose(trials[0], trials[1])
    assert np.std([t.mean() for t in trials]) > 1.0
    # Another hand has another pattern.
    other = SkinModel(0, params=SkinParams(hand_seed=1)).expected_rest_counts()
    assert np.corrcoef(pattern[0], other - other.mean())[0, 1] < 0.7
