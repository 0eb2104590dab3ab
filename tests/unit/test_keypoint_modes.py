"""Every keypoint mode (``--k 3..15``, ``--auto``, ``--set``) runs without a traceback, from the
proposal through the class suggestions to a stored and re-read template, on randomised synthetic
demonstrations (a property test: seeded, so a failure names its case), on the two real
recordings of the original rig in ``../shared/data/sensing_hand/`` and on their first and
second halves (skipped with a reason where ``../shared`` is absent).

``suggest_classes`` once crashed on a real 22 s demonstration (an empty slice when a contact
episode begins inside the look-ahead after a keypoint); the ``--set`` cases put keypoints just
before every contact onset to hit exactly that."""

from __future__ import annotations


import numpy as np
import pytest

from teachtool.keypoints import Keypoint, propose_keypoints, validate_indices
from teachtool.synthetic_demo import synthetic_demo
from teachtool.class_suggestions import suggest_classes
from teachtool.template import make_template, template_from_dict, template_to_dict
from teachtool.types import N_CHANNELS

from fakes import REAL_DATA

REAL = REAL_DATA
REAL_STEMS = ["test_1650898122", "test_1629809747"]
MODES = [("k", k) for k in range(3, 16)] + [("auto", None), ("set", None)]


def run_mode(t, pose, skin, mode, arg, rng):
    """What ``teachtool keypoints`` does for one mode; returns the template's classes."""
    n = len(t)
    if mode == "set":
        prop = propose_keypoints(t, pose, skin)
        onsets = [int(s) for s in np.flatnonzero(np.diff(prop.activity.contact.any(axis=1)
                                                         .astype(int)) == 1) + 1]
        picks = {0, n - 1}
        for s in onsets:  # just before every contact onset: inside the look-ahead margin
            picks.update(range(max(0, s - 3), s + 1))
        picks.update(int(i) for i in rng.integers(0, n, size=4))
        idx = validate_indices(sorted(picks), n)
        kps = [Keypoint(i, "set by operator") for i in idx]
    else:
        prop = propose_keypoints(t, pose, skin, k=arg if mode == "k" else None)
        kps = prop.keypoints
        if mode == "k":
            assert len(kps) == min(arg + 1, n)
    indices = [kp.index for kp in kps]
    sugg = suggest_classes(t, pose, indices, prop.activity, prop.motion)
    assert len(sugg) == len(indices)
    tpl = make_template(kps, pose, sugg)
    back = template_from_dict(template_to_dict(tpl), demo_pose=pose)
    assert [kp.index for kp in back.keypoints] == indices
    return [kp.class_name for kp in back.keypoints]


def random_demo(seed: int):
    """A synthetic grasp of random length and noise, with extra contacts of random channels at
    random places (so episodes begin anywhere relative to the keypoints)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(60, 400))
    d = synthetic_demo(n, seed=seed, drift_counts=float(rng.uniform(0, 80)),
                       noise_counts=float(rng.uniform(1, 6)),
                       skin_missing_rows=int(rng.integers(0, 8)))
    skin = d.skin.copy()
    for _ in range(int(rng.integers(0, 5))):
        a = int(rng.integers(0, n - 2))
        b = min(n, a + int(rng.integers(1, 40)))
        ch = rng.choice(N_CHANNELS, size=int(rng.integers(1, 6)), replace=False)
        skin[a:b, ch] += rng.uniform(100, 600)
    return d.t_s, d.pose, skin


@pytest.mark.parametrize("seed", range(12))
def test_every_mode_on_random_synthetic_demos(seed):
    t, pose, skin = random_demo(seed)
    rng = np.random.default_rng(1000 + seed)
    for mode, arg in MODES:
        if mode == "k" and arg + 1 > len(t):
            continue
        run_mode(t, pose, skin, mode, arg, rng)


def _real(stem):
    path = REAL / f"{stem}_data.csv"
    if not path.exists():
        pytest.skip(f"real recording {path} not present (../shared holds the project's data)")
    from teachtool.legacy import read_legacy_csv

    rec = read_legacy_csv(path).recording
    return rec.t_s, rec.pose, rec.skin


@pytest.mark.parametrize("part", ["whole", "first half", "second half"])
@pytest.mark.parametrize("stem", REAL_STEMS)
def test_every_mode_on_the_real_recordings(stem, part):
    t, pose, skin = _real(stem)
    h = len(t) // 2
    sl = {"whole": slice(None), "first half": slice(0, h), "second half": slice(h, None)}[part]
    t, pose, skin = t[sl], pose[sl], skin[sl]
    rng = np.random.default_rng(7)
    for mode, arg in MODES:
        run_mode(t, pose, skin, mode, arg, rng)
