"""The twin's barometric skin: contact forces and joint bending in, raw ADC counts out.

Each of the hand's 32 receptors is an air chamber in the Ecoflex skin, connected by a silicone tube
to an MPXH6300A absolute pressure sensor read by a 16-bit ADS1115 ADC (paper, Methods "Passive hand
design" and "Hand manufacturing"). The MuJoCo twin knows forces and joint angles; this module turns
them into what that hardware reports, so that everything downstream (keypoints, the LSTM, the TUI's
skin view) sees twin data that looks like the real recordings in
``shared/data/sensing_hand/``: resting levels of ~6500 counts with a per-channel pattern, a few
counts of noise, slow wander and drift, and contact responses of tens to hundreds of counts in
both directions.

The signal chain, per frame, per channel (all in ADC counts at the reference temperature unless
said otherwise):

1. pressure drive ``u = g * F_sat * tanh(F / F_sat)``: squeezing a chamber raises its pressure
   (counts go up); the chamber collapses at large forces (Table 1's maximum force), hence the
   saturation. Fingertip receptors sit shallower and are the more sensitive (high gain; Table 1's
   shallow design collapses at 1.6 N), joint receptors deeper (lower gain; Table 1's deep design
   reaches 5.8 N).
2. creep hysteresis: Ecoflex walls do not spring back at once. A memory ``m`` follows ``u`` up
   quickly (``creep_rise_tau_s``) and relaxes slowly (``creep_relax_tau_s``); the output is
   ``(1 - beta) * u + beta * m``, so the unloading path lies above the loading path and a small
   residual decays over tens of seconds after contact (seen in the real recording after a press).
3. bending, joint receptors only: the skin over the joints is not bonded, only held by friction,
   so it follows the bone with play. The chamber sees ``(1 - gamma) * bend + gamma * play(bend)``
   (a generalised play operator of half-width ``skin_play_rad``). ``bend_rad`` is the bending as
   the receptor feels it: positive squeezes the chamber (counts rise), negative stretches it
   (counts fall). The twin's ``TwinSim.receptor_bend()`` already gives it that way (flexion is
   positive on palmar receptors, negative on dorsal ones), so a contact that flexes a finger
   moves its joint receptors in both directions: that is where the real recordings' negative
   responses come from. To feed raw joint angles instead, set ``joint_bend_signs``.
4. baseline: resting level + per-hand channel offset (fixed by ``hand_seed``) + per-trial common
   and per-channel offsets + linear drift + a slow random wander (Ornstein-Uhlenbeck).
5. temperature: the chamber's trapped air obeys the ideal gas law at (near) constant volume, so
   absolute pressure scales with absolute temperature. The sensor output is linear in pressure,
   ``counts = k * P - c0``; hence ``counts_T = (counts + c0) * T / T_ref - c0``: about +22 counts
   per kelvin at 6525 counts.
6. supply: the sensor is ratiometric to its supply, which all channels share, so supply noise and
   wander scale every channel together (the common-mode noise measured in the real data).
7. white noise, rounding to integer counts and clipping to the ADC range.

Deterministic: the per-hand draws come from ``SkinParams.hand_seed``, everything per trial from the
seed given to ``__init__`` / ``reset``; the random numbers drawn per step do not depend on the
inputs, so the same seed and the same inputs give the same counts.

Imports numpy and ``teachtool.types`` only (no MuJoCo: the physics lives in ``sim.py``), so the
model can be tested and calibrated without a simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from teachtool.types import CHANNEL_MAP, DEFAULT_RATE_HZ, N_CHANNELS

#: Receptor kinds. A channel's kind decides its gains: "tip" (tactile only), "joint" (tactile and
#: bending), "palm" (tactile only).
KINDS = ("tip", "joint", "palm")

_ZERO_C_K = 273.15


def kinds_from_channel_map(channel_map: tuple[str, ...] = CHANNEL_MAP) -> tuple[str, ...]:
    """The receptor kind of each channel name (``thumb.tip0`` -> "tip", ``index.joint3`` ->
    "joint", ``palm.under_thumb`` -> "palm")."""
    out = []
    for name in channel_map:
        part = name.split(".", 1)[-1]
        if name.startswith("palm."):
            out.append("palm")
        elif part.startswith("tip"):
            out.append("tip")
        elif part.startswith("joint"):
            out.append("joint")
        else:
            raise ValueError(f"channel name {name!r}: cannot tell whether it is a tip, joint or "
                             "palm receptor")
    return tuple(out)


def _joint_positions(channel_map: tuple[str, ...]) -> tuple[int, ...]:
    """Index of each joint receptor within its finger (``index.joint3`` -> 3); -1 for others."""
    out = []
    for name in channel_map:
        part = name.split(".", 1)[-1]
        out.append(int(part[5:]) if part.startswith("joint") and part[5:].isdigit() else -1)
    return tuple(out)


@dataclass(frozen=True)
class SkinParams:
    """Every number of the skin model, with its physical meaning and unit.

    Defaults are calibrated against the real recording ``test_1650898122_data.csv`` (April 2022)
    by ``benchmarks/calibrate_skin.py``; see ``BENCHMARKS.md`` ("Skin model calibration").
    """

    # --- resting level and offsets -----------------------------------------------------------
    rest_level_counts: float = 6525.0
    """Mean resting reading over all channels at ``reference_temperature_c``, ADC counts. The
    April 2022 recording rests at ~6525, the August 2021 one at ~7815 (another day and setup:
    use 7815 to mimic it; that 20 % step is far more than temperature could explain)."""
    reference_temperature_c: float = 22.0
    """Temperature (deg C) at which ``rest_level_counts`` holds and the chambers were sealed."""
    hand_seed: int = 0
    """Which physical hand: seeds the per-channel offsets, gains and noise levels that stay the
    same from trial to trial. Change it to model another hand (or a rebuilt skin)."""
    hand_offset_std_counts: float = 22.0
    """Spread of the fixed per-channel resting offsets (sensor tolerance, tube length), counts.
    Real: channel pattern std ~23 counts, 0.56 correlated between the two recordings."""
    trial_offset_std_counts: float = 8.0
    """Spread of a per-trial shift common to all channels (the hand re-settling, ambient
    pressure), counts."""
    trial_channel_offset_std_counts: float = 4.0
    """Spread of a per-trial, per-channel shift (air slowly exchanging through the silicone, the
    skin sitting slightly differently), counts."""

    # --- noise, wander and drift ---------------------------------------------------------------
    noise_std_counts: float = 3.5
    """Median per-channel white (sample-to-sample) noise, counts (sensor + ADC). Real: 3.5."""
    noise_spread: float = 0.25
    """Log-normal sigma of the per-channel noise level across the hand (real range 2.2-6.8)."""
    wander_std_counts: float = 2.7
    """Stationary std of each channel's slow random wander (Ornstein-Uhlenbeck), counts."""
    wander_tau_s: float = 2.0
    """Correlation time of the per-channel wander, seconds."""
    drift_rate_std_counts_per_s: float = 0.15
    """Spread of each channel's linear drift rate within a trial, counts per second (real: median
    |slope| ~0.1 counts/s over 25 s)."""
    supply_noise_rel: float = 1.5e-4
    """White noise of the shared sensor supply, relative (1.5e-4 is ~1 count at 6500): moves
    every channel together."""
    supply_wander_rel: float = 2.8e-4
    """Stationary relative std of the supply's slow wander (shared by all channels)."""
    supply_wander_tau_s: float = 2.0
    """Correlation time of the supply wander, seconds."""

    # --- tactile response ----------------------------------------------------------------------
    tip_gain_counts_per_n: float = 150.0
    """Small-force sensitivity of a fingertip receptor to its local normal force, counts per
    newton: a 0.1-0.7 N holding contact gives ~15-100 counts, as holding moves real channels by
    tens of counts. (Table 1's shallow design gives ~570 counts/N under a 4 mm indenter at
    187.5 uV per count, an upper bound: a contact spread over the fingertip squeezes one 2 mm
    chamber less.)"""
    joint_gain_counts_per_n: float = 80.0
    """Small-force sensitivity of a joint receptor (deep, low volume), counts per newton. Chosen
    so a 1-3 N press gives ~80-230 counts, like the index joints in the real press (~210)."""
    palm_gain_counts_per_n: float = 100.0
    """Small-force sensitivity of a palm receptor (close to the surface), counts per newton."""
    tip_saturation_force_n: float = 1.6
    """Force scale at which a fingertip chamber collapses (Table 1, shallow design: 1.6 N)."""
    joint_saturation_force_n: float = 5.8
    """Force scale at which a joint chamber collapses (Table 1, deep design: 5.8 N)."""
    palm_saturation_force_n: float = 3.0
    """Force scale at which a palm chamber collapses, newtons."""
    gain_spread: float = 0.35
    """Log-normal sigma of per-channel gains across the hand (receptor geometry, tube volume)."""

    # --- bending response (joint receptors) ----------------------------------------------------
    bend_gain_counts_per_rad: float = 300.0
    """Median sensitivity of a joint receptor to the bending of its joint, counts per radian:
    after the skin's play, 4 deg gives ~15 counts and 15 deg ~70 (real bending-like falls during
    the press: up to ~30 counts)."""
    joint_bend_signs: tuple[int, ...] = (1, 1, 1, 1, 1, 1)
    """Sign applied to ``bend_rad`` for joint receptors 0..5 of a finger (repeated if a finger has
    more). All +1 (default): ``bend_rad`` already says how the receptor feels the bending,
    positive = squeezed, as ``TwinSim.receptor_bend()`` gives it. If ``bend_rad`` is the raw
    joint flexion instead, use +1 for palmar chambers (squeezed by flexion) and -1 for dorsal ones
    (stretched), e.g. (1, -1, 1, -1, 1, -1) for palmar/dorsal pairs at three joints."""

    # --- hysteresis ------------------------------------------------------------------------------
    creep_fraction: float = 0.04
    """Share of the pressure response that goes through the slow-relaxing wall memory (beta).
    Real: ~7 counts stay on the index joints 10 s after a ~210-count press."""
    creep_rise_tau_s: float = 0.3
    """Time for the wall memory to follow an increasing load, seconds."""
    creep_relax_tau_s: float = 30.0
    """Time for the wall memory to relax after unloading, seconds."""
    skin_play_rad: float = 0.035
    """Half-width of the play between unbonded skin and bone at the joints, radians (2 deg)."""
    skin_play_fraction: float = 0.5
    """Share of the bending that goes through the play (gamma); the rest follows the bone."""

    # --- sensor, temperature, ADC --------------------------------------------------------------
    sensor_zero_offset_counts: float = 94.0
    """c0 in ``counts = k * P - c0``: the MPXH6300A transfer function ``Vout = Vs * (0.00318 *
    P/kPa - 0.00353)`` at Vs = 5 V and 187.5 uV per count; only used for the temperature scaling."""
    thermal_coupling: float = 1.0
    """How much of the ideal-gas (constant-volume) pressure change with temperature reaches the
    sensor: 1 for a rigid chamber; less if the soft walls give way."""
    adc_min_counts: int = 0
    """Lowest count the reading can take (ADC range)."""
    adc_max_counts: int = 65535
    """Highest count the reading can take (16-bit ADC range)."""
    channel_kinds: tuple[str, ...] | None = None
    """Kind ("tip", "joint", "palm") of each channel; None derives it from
    ``teachtool.types.CHANNEL_MAP`` (needs 32 channels)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"SkinParams.{f.name} must be finite, got {v!r}")
        nonneg = [
            "hand_offset_std_counts", "trial_offset_std_counts", "trial_channel_offset_std_counts",
            "noise_std_counts", "noise_spread", "wander_std_counts", "drift_rate_std_counts_per_s",
            "supply_noise_rel", "supply_wander_rel", "tip_gain_counts_per_n",
            "joint_gain_counts_per_n", "palm_gain_counts_per_n", "gain_spread",
            "bend_gain_counts_per_rad", "skin_play_rad", "thermal_coupling",
        ]
        for name in nonneg:
            if getattr(self, name) < 0:
                raise ValueError(f"SkinParams.{name} must be >= 0, got {getattr(self, name)!r}")
        positive = [
            "wander_tau_s", "supply_wander_tau_s", "tip_saturation_force_n",
            "joint_saturation_force_n", "palm_saturation_force_n", "creep_rise_tau_s",
            "creep_relax_tau_s",
        ]
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"SkinParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("creep_fraction", "skin_play_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(
                    f"SkinParams.{name} must be in [0, 1], got {getattr(self, name)!r}")
        if self.reference_temperature_c <= -_ZERO_C_K:
            raise ValueError("SkinParams.reference_temperature_c must be above absolute zero")
        if not self.adc_min_counts < self.adc_max_counts:
            raise ValueError("SkinParams.adc_min_counts must be below adc_max_counts")
        if len(self.joint_bend_signs) == 0 or any(s not in (-1, 0, 1)
                                                  for s in self.joint_bend_signs):
            raise ValueError("SkinParams.joint_bend_signs must be a non-empty tuple of -1, 0 or +1")
        if self.channel_kinds is not None and any(k not in KINDS for k in self.channel_kinds):
            raise ValueError(f"SkinParams.channel_kinds entries must be one of {KINDS}")


class SkinModel:
    """The 32 receptors of one hand, one trial at a time.

    ``seed`` draws the trial (offsets, drift, noise); the hand itself (fixed offsets, gains, noise
    levels) comes from ``params.hand_seed``. ``temperature_c`` is the skin's temperature in deg C;
    it may be changed between steps (attribute ``temperature_c``).
    """

    def __init__(
        self,
        seed: int,
        temperature_c: float = 22.0,
        n_channels: int = N_CHANNELS,
        params: SkinParams | None = None,
    ) -> None:
        self.params = params if params is not None else SkinParams()
        p = self.params
        if n_channels < 1:
            raise ValueError(f"n_channels must be >= 1, got {n_channels}")
        if p.channel_kinds is not None:
            if len(p.channel_kinds) != n_channels:
                raise ValueError(
                    f"SkinParams.channel_kinds has {len(p.channel_kinds)} entries but "
                    f"n_channels is {n_channels}"
                )
            kinds = tuple(p.channel_kinds)
            # Without names, number the joint receptors in order for the bend-sign pattern.
            k = 0
            jp = []
            for kind in kinds:
                jp.append(k if kind == "joint" else -1)
                k += kind == "joint"
            joint_pos = tuple(jp)
        elif n_channels == len(CHANNEL_MAP):
            kinds = kinds_from_channel_map(CHANNEL_MAP)
            joint_pos = _joint_positions(CHANNEL_MAP)
        else:
            raise ValueError(
                f"n_channels={n_channels} differs from the channel map's {len(CHANNEL_MAP)}: "
                "give SkinParams.channel_kinds to say what each channel is"
            )
        self.n_channels = n_channels
        self.kinds: tuple[str, ...] = kinds
        self._is_joint = np.array([k == "joint" for k in kinds])
        self.temperature_c = float(temperature_c)

        # Per-hand draws: the same for every trial of this hand.
        hand = np.random.default_rng([int(p.hand_seed) % 2**64, 0x5EED])
        n = n_channels
        self.hand_offset_counts = p.hand_offset_std_counts * hand.standard_normal(n)
        gain = np.array([
            {"tip": p.tip_gain_counts_per_n, "joint": p.joint_gain_counts_per_n,
             "palm": p.palm_gain_counts_per_n}[k] for k in kinds
        ])
        self.gain_counts_per_n = gain * np.exp(p.gain_spread * hand.standard_normal(n))
        self.saturation_force_n = np.array([
            {"tip": p.tip_saturation_force_n, "joint": p.joint_saturation_force_n,
             "palm": p.palm_saturation_force_n}[k] for k in kinds
        ])
        signs = np.array([
            p.joint_bend_signs[j % len(p.joint_bend_signs)] if j >= 0 else 0 for j in joint_pos
        ], dtype=float)
        bend_mag = p.bend_gain_counts_per_rad * np.exp(p.gain_spread * hand.standard_normal(n))
        self.bend_gain_counts_per_rad = np.where(self._is_joint, signs * bend_mag, 0.0)
        self.noise_std_counts = p.noise_std_counts * np.exp(
            p.noise_spread * hand.standard_normal(n))

        self.reset(seed)

    # ------------------------------------------------------------------------------------------
    @property
    def temperature_c(self) -> float:
        """Skin temperature, deg C."""
        return self._temperature_c

    @temperature_c.setter
    def temperature_c(self, value: float) -> None:
        value = float(value)
        if not math.isfinite(value) or value <= -_ZERO_C_K:
            raise ValueError("temperature_c must be a finite temperature above absolute zero, "
                             f"got {value!r}")
        self._temperature_c = value

    def reset(self, seed: int) -> None:
        """Start a new trial: draw its offsets, drift rates and noise stream from ``seed``, and
        clear the hysteresis state (the hand rested long enough between trials)."""
        p = self.params
        n = self.n_channels
        self.seed = int(seed)
        # Any int is a valid seed (a negative one maps into numpy's unsigned seed range).
        self._rng = np.random.default_rng([self.seed % 2**64, 0x5C1])
        rng = self._rng
        self.trial_offset_counts = (
            p.trial_offset_std_counts * rng.standard_normal()
            + p.trial_channel_offset_std_counts * rng.standard_normal(n)
        )
        self.drift_rate_counts_per_s = p.drift_rate_std_counts_per_s * rng.standard_normal(n)
        self._wander = p.wander_std_counts * rng.standard_normal(n)
        self._supply_wander = p.supply_wander_rel * rng.standard_normal()
        self._memory = np.zeros(n)
        self._play = np.zeros(n)
        self._t0: float | None = None
        self._t_last: float | None = None

    def expected_rest_counts(self) -> np.ndarray:
        """Noise-free resting reading of each channel at the start of this trial at the current
        temperature, float counts (what the mean of many frames at rest tends to)."""
        c = self.params.rest_level_counts + self.hand_offset_counts + self.trial_offset_counts
        return self._apply_temperature(c)

    def _apply_temperature(self, counts_ref: np.ndarray) -> np.ndarray:
        p = self.params
        ratio = (self._temperature_c + _ZERO_C_K) / (p.reference_temperature_c + _ZERO_C_K)
        ratio = 1.0 + p.thermal_coupling * (ratio - 1.0)
        c0 = p.sensor_zero_offset_counts
        return (counts_ref + c0) * ratio - c0

    def step(self, force_n: np.ndarray, bend_rad: np.ndarray, t_s: float) -> np.ndarray:
        """One skin frame.

        ``force_n``: (n,) local contact normal force on each receptor, newtons (>= 0; small
        negative values from the solver are treated as 0). ``bend_rad``: (n,) bending of each
        joint receptor's joint from its rest angle as the receptor feels it, radians: positive
        squeezes the chamber (flexion on a palmar receptor, extension on a dorsal one), times
        ``joint_bend_signs``; ignored for tip and palm receptors. ``t_s``: the frame's time on the
        rig clock, seconds; must not go backwards. Returns (n,) int64 ADC counts.
        """
        p = self.params
        n = self.n_channels
        force = np.asarray(force_n, dtype=float)
        bend = np.asarray(bend_rad, dtype=float)
        if force.shape != (n,) or bend.shape != (n,):
            raise ValueError(
                f"SkinModel.step: force_n and bend_rad must have shape ({n},), "
                f"got {force.shape} and {bend.shape}"
            )
        if not (np.all(np.isfinite(force)) and np.all(np.isfinite(bend))):
            raise ValueError("SkinModel.step: force_n and bend_rad must be finite (got NaN or inf)")
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f"SkinModel.step: t_s must be finite, got {t_s!r}")
        if self._t_last is None:
            self._t0 = t_s
            dt = 1.0 / DEFAULT_RATE_HZ  # the first frame's state is as if it had rested one frame
        else:
            dt = t_s - self._t_last
            if dt < 0:
                raise ValueError(
                    f"SkinModel.step: time went backwards ({self._t_last} s -> {t_s} s)")
        self._t_last = t_s

        # Random numbers first, a fixed count per step, so the stream never depends on the inputs.
        z = self._rng.standard_normal(2 * n + 2)
        z_white, z_wander, z_sup = z[:n], z[n:2 * n], z[2 * n:]

        # 1. Pressure drive from squeezing the chamber.
        f = np.maximum(force, 0.0)
        fs = self.saturation_force_n
        u = self.gain_counts_per_n * fs * np.tanh(f / fs)

        # 2. Creep: wall memory rises fast, relaxes slowly.
        a_up = 1.0 - math.exp(-dt / p.creep_rise_tau_s)
        a_dn = 1.0 - math.exp(-dt / p.creep_relax_tau_s)
        a = np.where(u > self._memory, a_up, a_dn)
        self._memory = self._memory + a * (u - self._memory)
        pressure = (1.0 - p.creep_fraction) * u + p.creep_fraction * self._memory

        # 3. Bending through the skin's play on the bone (joint receptors only).
        b = np.where(self._is_joint, bend, 0.0)
        w = p.skin_play_rad
        self._play = np.clip(self._play, b - w, b + w)
        q = (1.0 - p.skin_play_fraction) * b + p.skin_play_fraction * self._play
        bending = self.bend_gain_counts_per_rad * q

        # 4. Baseline: level, offsets, drift, wander.
        rho = math.exp(-dt / p.wander_tau_s)
        self._wander = (rho * self._wander
                        + p.wander_std_counts * math.sqrt(1.0 - rho * rho) * z_wander)
        rho_s = math.exp(-dt / p.supply_wander_tau_s)
        self._supply_wander = (
            rho_s * self._supply_wander
            + p.supply_wander_rel * math.sqrt(1.0 - rho_s * rho_s) * z_sup[0]
        )
        baseline = (
            p.rest_level_counts + self.hand_offset_counts + self.trial_offset_counts
            + self.drift_rate_counts_per_s * (t_s - self._t0) + self._wander
        )

        # 5.-7. Temperature (ideal gas), shared supply, white noise, ADC.
        counts = self._apply_temperature(baseline + pressure + bending)
        counts = counts * (1.0 + self._supply_wander + p.supply_noise_rel * z_sup[1])
        counts = counts + self.noise_std_counts * z_white
        counts = np.clip(np.rint(counts), p.adc_min_counts, p.adc_max_counts)
        return counts.astype(np.int64)


# ----------------------------------------------------------------------------------------------
# Statistics used to compare model and real recordings the same way (calibration script, tests).

def rest_noise_counts(counts: np.ndarray) -> np.ndarray:
    """Per-channel sample-to-sample noise of a (frames, channels) block at rest, counts:
    std of first differences / sqrt(2), which ignores slow wander and drift."""
    x = np.asarray(counts, dtype=float)
    if x.ndim != 2 or x.shape[0] < 3:
        raise ValueError("rest_noise_counts needs a (frames >= 3, channels) array")
    return np.diff(x, axis=0).std(axis=0, ddof=1) / math.sqrt(2.0)


def common_mode_noise_counts(counts: np.ndarray) -> float:
    """Sample-to-sample noise of the all-channel mean of a (frames, channels) block, counts."""
    x = np.asarray(counts, dtype=float).mean(axis=1)
    return float(np.diff(x).std(ddof=1) / math.sqrt(2.0))


def structure_counts(counts: np.ndarray, lag_frames: int) -> float:
    """sqrt of the median over channels of half the mean squared change over ``lag_frames``
    frames, counts: grows with the lag when there is wander or drift."""
    x = np.asarray(counts, dtype=float)
    d = x[lag_frames:] - x[:-lag_frames]
    return float(np.sqrt(np.median((d * d).mean(axis=0)) / 2.0))


def drift_rates_counts_per_s(counts: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Per-channel least-squares slope of a (frames, channels) block over time, counts/s."""
    x = np.asarray(counts, dtype=float)
    t = np.asarray(t_s, dtype=float)
    tc = t - t.mean()
    return (tc[:, None] * (x - x.mean(axis=0))).sum(axis=0) / (tc * tc).sum()
