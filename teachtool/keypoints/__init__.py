"""Keypoint proposal: where to cut a demonstration D into the simplified trajectory R.

The paper subsamples a kinaesthetic demonstration into keypoints at interaction 'inflection'
points. Here they are proposed from the data instead of typed by hand:

- **Sensor events** (skin): contact onsets and releases per finger group, and peaks of the
  aggregate contact activity. Raw ADC counts are first made comparable across channels and over
  time: a per-channel baseline that follows slow drift (see ``skin_activity``) is subtracted and
  the difference is divided by a per-channel noise scale, so thresholds are in noise units.
- **Motion events** (wrist pose): the wrist starts, stops, pauses or slows down between two
  motions, or changes direction.
- **Geometry**: points that keep linear interpolation between keypoints (slerp for rotations)
  close to the demonstration.

``propose_keypoints`` picks ``k`` segments (k + 1 keypoints, first and last sample included: the
paper's "seven keypoints" of Figure 5B are 7 segments between 8 points), or, in automatic mode,
the fewest keypoints it finds such that interpolation stays within a position/rotation tolerance
while keeping every sensor event. Every keypoint says why it was chosen.

Interpolation is what the replay does: position linear in time between keypoints at the
recorded sample times, rotation by slerp on the shortest arc (not component-wise: UR rotation
vectors flip sign through 180 degrees, where component-wise interpolation would swing the hand
through a different orientation). The error is measured at the same times (the replayed sample i
against demo sample i) as distance (mm) and geodesic angle (degrees), so a hand-guided motion
that speeds up and slows down along a straight line still needs keypoints to be reproduced in
time.

Editing helpers (add, remove, nudge, set) validate a keypoint list for the UI and the CLI and
raise ``UserError`` with a message saying what is wrong.

Inputs are arrays: ``t_s (N,)`` seconds, ``pose (N, 6)`` (x, y, z metres; rotation vector
radians, robot base frame), ``skin (N, 32)`` raw ADC counts, NaN where a row has no reading.
Pure functions over numpy/scipy: must not import torch, MuJoCo or Textual.

The package, by idea: ``model`` (settings, events, keypoints, the proposal), ``skin`` (baseline,
noise scale, contact, sensor events), ``motion`` (wrist speed, motion events), ``rotations``
(quaternions, slerp, unwrapped rotation vectors, interpolation between keypoints), ``fit``
(interpolation error), ``selection`` (``propose_keypoints``, pruning, reasons, scoring),
``editing`` (set, add, remove, nudge). A synthetic demonstration for tests and benchmarks is in
``teachtool.synthetic_demo``.
"""

from teachtool.keypoints.model import (
    DEFAULT_SETTINGS, Event, FIRST_REASON, Keypoint, LAST_REASON, Motion, Proposal,
    ProposalSettings, SkinActivity, UNTIL_REASON,
)
from teachtool.keypoints.skin import sensor_events, skin_activity
from teachtool.keypoints.motion import motion_events, wrist_motion
from teachtool.keypoints.rotations import (
    angle_between, continuous_rotvec, interpolate, interpolate_between, quaternions, slerp,
    unwrap_rotvec,
)
from teachtool.keypoints.fit import interpolation_error, max_error
from teachtool.keypoints.selection import compare_keypoints, propose_keypoints, score_keypoints
from teachtool.keypoints.editing import (
    add_keypoint, nudge_keypoint, remove_keypoint, set_keypoints, validate_indices,
)

__all__ = [
    "DEFAULT_SETTINGS", "Event", "FIRST_REASON", "Keypoint", "LAST_REASON", "Motion", "Proposal",
    "UNTIL_REASON",
    "ProposalSettings", "SkinActivity", "sensor_events", "skin_activity", "motion_events",
    "wrist_motion", "angle_between", "continuous_rotvec", "interpolate", "interpolate_between",
    "quaternions", "slerp", "unwrap_rotvec", "interpolation_error", "max_error",
    "compare_keypoints", "propose_keypoints", "score_keypoints", "add_keypoint", "nudge_keypoint",
    "remove_keypoint",
    "set_keypoints", "validate_indices",
]
