"""The Teach screen heatmap's full-colour scale, following the skin's data (no Textual: the rig
controller updates it once per sample, so what the screen shows depends on the samples alone,
not on when the UI happened to poll)."""

from __future__ import annotations

import numpy as np

#: Departure from rest (ADC counts) drawn at full colour before any data has arrived.
HEAT_FULL_SCALE = 150.0


class HeatScale:
    """A heatmap full scale (ADC counts) that follows the data: never below ``noise_units``
    times the skin's own noise (the robust spread of frame-to-frame changes of the departures,
    median over channels, over the last ``window`` frames), so resting noise stays dark on a
    noisy skin as on a quiet one, and otherwise the largest departure of the last ``window``
    frames, so a light touch on a quiet skin shows as clearly as a firm press. Before
    ``min_frames`` frames it is ``initial``."""

    def __init__(self, initial: float = HEAT_FULL_SCALE, noise_units: float = 12.0,
                 window: int = 100, min_frames: int = 5) -> None:
        self.initial = float(initial)
        self.noise_units = float(noise_units)
        self.window = int(window)
        self.min_frames = int(min_frames)
        self._frames: list[np.ndarray] = []
        self.value = self.initial

    def update(self, delta: np.ndarray | None) -> float:
        if delta is None:
            return self.value
        d = np.asarray(delta, float)
        if not np.all(np.isfinite(d)):
            return self.value
        if self._frames and np.array_equal(d, self._frames[-1]):
            return self.value  # a repeated frame carries no new noise sample
        self._frames.append(d)
        del self._frames[:-self.window]
        if len(self._frames) < self.min_frames:
            return self.value
        f = np.vstack(self._frames)
        ch = np.diff(f, axis=0)
        noise = float(np.median(1.4826 * np.median(np.abs(ch), axis=0) / np.sqrt(2.0)))
        peak = float(np.abs(f).max())
        self.value = max(self.noise_units * max(noise, 1.0), peak)
        return self.value
