"""Settings of the failure predictor: network architecture, input normalisation, augmentation and
training. Plain dataclasses (numpy-free, torch-free) so the UI can build and show them without
importing torch.

Every field says what it means and in which unit. Defaults reproduce the paper's network
("Network Architecture and Training"): LSTM 60 (sequence output) -> dropout 0.2 -> LSTM 15 (last
output) -> fully connected -> one regression output, target 1 = failure, 0 = success, training set
expanded 80x by clipping each sequence at a random length between 5 and 15 s plus noise that
decays exponentially with time.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from teachtool.ranges import RATE_HZ, Range, RangeError
from teachtool.types import DEFAULT_RATE_HZ, N_CHANNELS

#: The documented range of each number of a ``ModelConfig`` (and so of a model file): a file
#: with a negative hidden size or a zero clip is refused when read, not when it runs.
MODEL_RANGES: dict[str, Range] = {
    "n_skin_channels": Range(1, 1024, "channels", integer=True),
    "rate_hz": RATE_HZ,
    "hidden1": Range(1, 4096, "units", integer=True),
    "hidden2": Range(1, 4096, "units", integer=True),
    "dropout": Range(0.0, 1.0, hi_open=True),
    "baseline_samples": Range(1, 10000, "samples", integer=True),
    #: A scale floor above the ADC's whole range (65535 counts) would flatten every input.
    "min_scale_counts": Range(0.0, 65535.0, "counts", lo_open=True),
    "input_clip": Range(0.0, 1e6, lo_open=True),
}


@dataclass
class ModelConfig:
    """Architecture and inputs of the network (what a saved model needs to be rebuilt)."""

    channels: tuple[int, ...] = tuple(range(N_CHANNELS))
    """Skin channel indices (0..31, see ``teachtool.types.CHANNEL_MAP``) fed to the network, in
    order. Default: all 32 receptors."""

    n_skin_channels: int = N_CHANNELS
    """How many skin channels a recording row has (the model refuses recordings with another
    count)."""

    rate_hz: float = DEFAULT_RATE_HZ
    """Sampling rate the model was trained at, in Hz (samples per second). Clip lengths,
    evaluation lengths and the decision warm-up are counted in samples at this rate."""

    hidden1: int = 60
    """Units of the first LSTM layer (sequence-to-sequence). Paper: 60."""

    hidden2: int = 15
    """Units of the second LSTM layer (sequence-to-one: its last output feeds the regression).
    Paper: 15."""

    dropout: float = 0.2
    """Dropout probability between the two LSTM layers (training only). Paper: 0.2."""

    mode_head: bool = False
    """Add a small second head that classifies the outcome code (S1, F1, F2, ...) from the same
    last LSTM output. Off by default: the paper's network has only the failure regression."""

    running_extrema: bool = False
    """Also feed the network, beside each normalised channel, its largest and smallest value so
    far in the trial (a causal running max and min: 3 inputs per channel), the features the
    linear probe of ``benchmarks/info_probe.py`` reads. Off by default (the paper's network reads
    the channels alone): on 1300 and 2600 twin trials it moved the 8 s accuracy by no more than
    the training seed does (BENCHMARKS.md, "5200 training trials"). Computed inside the network
    from the normalised channels, so the augmentation noise passes through them as through the
    channels."""

    baseline_samples: int = 20
    """Per-trial baseline: each channel's mean over the first this-many samples is subtracted
    (the original lab code used 20). Before that many samples exist, the running mean of the
    samples so far is used, so the normalisation is causal and streaming equals batch."""

    min_scale_counts: float = 5.0
    """Floor of the per-channel scale, in ADC counts, so a channel that never moved in training
    (dead or never touched) is not blown up from a few counts of noise."""

    input_clip: float = 10.0
    """Normalised inputs are clipped to +-this (in units of the channel's training scale), so a
    garbled serial value cannot drive the LSTM far outside what it was trained on."""

    @property
    def n_inputs(self) -> int:
        """Skin channels the network reads (and the normalisation scales)."""
        return len(self.channels)

    @property
    def n_net_inputs(self) -> int:
        """Inputs of the first LSTM: the channels, and their running max and min when on."""
        return self.n_inputs * (3 if self.running_extrema else 1)

    def validate(self, where: str = "model_config") -> None:
        """Refuse a number outside ``MODEL_RANGES`` or a channel outside the skin: RangeError
        (a UserError and a ValueError) naming ``where.field``."""
        for name, rng in MODEL_RANGES.items():
            setattr(self, name, rng.check(getattr(self, name), f"{where}.{name}"))
        for flag in ("mode_head", "running_extrema"):
            if not isinstance(getattr(self, flag), bool):
                raise RangeError(f"{where}.{flag}", f"must be true or false (got "
                                                    f"{getattr(self, flag)!r})")
        chans = Range(0, self.n_skin_channels - 1, integer=True)
        if not self.channels:
            raise RangeError(f"{where}.channels", "needs at least one channel")
        self.channels = tuple(chans.check(c, f"{where}.channels[{j}]")
                              for j, c in enumerate(self.channels))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        if "channels" in kw:
            kw["channels"] = tuple(kw["channels"])  # checked, as numbers, by validate()
        return cls(**kw)


@dataclass
class TrainConfig:
    """How a model is trained from labelled trials."""

    model: ModelConfig = field(default_factory=ModelConfig)
    """The network being trained."""

    held_out: float = 40 / 650
    """Trials kept out of training for testing, split before any augmentation, stratified by
    outcome label and seeded. A value below 1 is a fraction of the trials (default 40/650, about
    6 %, as the paper kept 40 of 650); 1 or more is a count of trials. 0 keeps none (the card then
    has no held-out accuracy)."""

    augment_factor: int = 80
    """Augmented copies of every training trial per epoch (paper: 80). Each copy is one
    (noise draw, clip length) pair."""

    clips_per_draw: int = 10
    """Clip lengths read from one noisy copy in one forward pass. The LSTM is causal, so its
    output at step L of a sequence equals its output on the sequence clipped at L: reading C clip
    points from one pass is the same as C clipped copies sharing one noise draw, at 1/C of the
    cost. ``augment_factor`` must be a multiple of it; 1 gives the literal one-pass-per-copy
    scheme."""

    clip_min_s: float = 5.0
    """Shortest clip length, seconds from the trial's first skin sample (paper: 5 s)."""

    clip_max_s: float = 15.0
    """Longest clip length, seconds (paper: 15 s). Training never looks past it."""

    noise_std: float = 0.3
    """Augmentation noise at t = 0, in normalised units (multiples of each channel's training
    scale). Gaussian, independent per sample and channel."""

    noise_tau_s: float = 3.0
    """Time constant of the noise's exponential decay, seconds: std(t) = noise_std *
    exp(-t / noise_tau_s)."""

    epochs: int = 4
    """Passes over the augmented training set (each pass = 80 clipped copies of every trial).
    4, measured on 650 twin trials: longer training memorises the trials (loss → 0) and the
    held-out accuracy at 15 s falls (40 held-out trials: 1.00 at 4 epochs, 0.93 at 8, 0.88 at 12,
    0.83 at 24; BENCHMARKS.md, "Shipped model")."""

    batch_size: int = 128
    """Noisy copies (sequences) per optimiser step."""

    lr: float = 3e-3
    """Adam learning rate at the start; decays by cosine to ``lr * lr_final_ratio``."""

    lr_final_ratio: float = 0.1
    """Learning rate at the last epoch as a fraction of ``lr``."""

    grad_clip: float = 1.0
    """Gradient norm clip (LSTMs occasionally spike)."""

    mode_loss_weight: float = 0.3
    """Weight of the outcome-code cross-entropy when ``model.mode_head`` is on."""

    threads: int = 1
    """torch CPU threads while training; 0 = all cores. Default 1: at these sizes (batch 128,
    60 units) a second thread gains about 30 % on an idle 2-core machine but can lose several
    times that when the cores are shared (OpenMP threads wait on each other), and one thread
    leaves a core to the UI and the rig."""

    eval_lengths_s: tuple[float, ...] = tuple(float(s) for s in range(5, 16))
    """Data lengths, seconds, at which held-out accuracy is reported (paper Fig 6A: 5..15 s)."""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        d["eval_lengths_s"] = list(self.eval_lengths_s)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        if "model" in kw:
            kw["model"] = ModelConfig.from_dict(kw["model"])
        if "eval_lengths_s" in kw:
            kw["eval_lengths_s"] = tuple(float(s) for s in kw["eval_lengths_s"])
        return cls(**kw)

    def validate(self) -> None:
        """Raise ValueError naming the field that is out of range."""
        if self.augment_factor < 1 or self.clips_per_draw < 1:
            raise ValueError("augment_factor and clips_per_draw must be at least 1")
        if self.augment_factor % self.clips_per_draw:
            raise ValueError(
                f"augment_factor ({self.augment_factor}) must be a multiple of clips_per_draw "
                f"({self.clips_per_draw})")
        if not 0 < self.clip_min_s <= self.clip_max_s:
            raise ValueError("need 0 < clip_min_s <= clip_max_s")
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch_size must be at least 1")
        if self.held_out < 0:
            raise ValueError("held_out must be >= 0")
        m = self.model
        if not m.channels or any(not 0 <= c < m.n_skin_channels for c in m.channels):
            raise ValueError(f"channels must be indices in 0..{m.n_skin_channels - 1}")
        if not 0 <= m.dropout < 1:
            raise ValueError("dropout must be in [0, 1)")
        if m.baseline_samples < 1:
            raise ValueError("baseline_samples must be at least 1")
        m.validate("model")
