"""Templates: keypoints R with one interaction class each (``teachtool.interaction_classes``:
what a class is, the built-in ones and user class files), adapted to a new object as T = R + Δ,
and the template's storage dict (written as TOML by the session module). Class suggestions for
proposed keypoints are in ``class_suggestions``; the replay trajectory built from a template is
in ``replay``.

Core module: numpy/scipy only; must not import torch, MuJoCo or Textual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from teachtool.errors import FileFormatError, UserError
from teachtool.interaction_classes import (  # noqa: F401 - re-exported for callers
    ALIASES, InteractionClass, _is_num, builtin_classes, load_classes, resolve_class,
)
from teachtool.keypoints import Keypoint, unwrap_rotvec, validate_indices
from teachtool.object_geometry import (
    DEFAULT_REST, RestGeometry, away_from_thumb, half_width_m, is_flat_topped,
    surface_point_delta, surface_point_m,
)
from teachtool.types import ObjectSpec

#: Version of the template storage dict.
SCHEMA_VERSION = 1
#: Default thumb direction in the tool frame: +y. The twin's hand model (or a lab's mounting)
#: sets the template's ``thumb_axis`` when its thumb points elsewhere: a session's
#: ``thumb_axis`` (session.toml) or ``teachtool keypoints --thumb-axis`` sets a new template's.
#: (In the twin the thumb opposes the fingers along tool x, so there (-1, 0, 0) is the
#: direction from the fingertips toward the thumb.)
DEFAULT_THUMB_AXIS = (0.0, 1.0, 0.0)


# --------------------------------------------------------------------------- templates


@dataclass
class TemplateKeypoint:
    """One keypoint of a template: demo sample index, why it was proposed, its class, the class
    suggested for it and why, and its pose (6,) (m, rad; from the demo)."""

    index: int
    reason: str
    class_name: str
    suggested_class: str = "free"
    suggestion_reason: str = ""
    pose: np.ndarray | None = None


@dataclass
class Template:
    """Keypoints R with their classes. ``n_samples``: length of the demonstration the indices
    point into. ``thumb_axis``: unit vector, tool frame. ``classes_file``: user class file (path as
    given) or None."""

    n_samples: int
    keypoints: list[TemplateKeypoint]
    tol_mm: float = 2.0
    tol_deg: float = 2.0
    thumb_axis: tuple[float, float, float] = DEFAULT_THUMB_AXIS
    classes_file: str | None = None
    classes: dict[str, InteractionClass] = field(default_factory=builtin_classes)
    #: B of ``--until B``: the keypoints cover samples 0..B (the last keypoint is B) and the
    #: replay plays the samples after B as recorded. None: the whole demonstration.
    until: int | None = None

    @property
    def indices(self) -> list[int]:
        return [kp.index for kp in self.keypoints]

    @property
    def last(self) -> int:
        """The last keyframed sample: ``until``, or the demonstration's last sample."""
        return self.n_samples - 1 if self.until is None else int(self.until)

    @property
    def poses(self) -> np.ndarray:
        """(K, 6) keypoint poses; UserError if the template was loaded without them."""
        if any(kp.pose is None for kp in self.keypoints):
            raise UserError("the template has no keypoint poses: load it together with its demo")
        return np.vstack([np.asarray(kp.pose, dtype=float) for kp in self.keypoints])

    def tag(self, position: int, class_name: str) -> "Template":
        """Set the class of the keypoint at ``position`` (0-based position in the list)."""
        if not 0 <= position < len(self.keypoints):
            raise UserError(f"no keypoint {position}: the template has keypoints "
                            f"0..{len(self.keypoints) - 1}")
        self.keypoints[position].class_name = resolve_class(class_name, self.classes).name
        return self

    def position_of_index(self, index: int) -> int:
        """List position of the keypoint at sample ``index``."""
        for j, kp in enumerate(self.keypoints):
            if kp.index == index:
                return j
        raise UserError(f"sample {index} is not a keypoint; keypoints are at samples "
                        f"{', '.join(str(i) for i in self.indices)}")


def _unit_axis(axis, what="thumb_axis") -> tuple[float, float, float]:
    a = np.asarray(axis, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-9:
        raise UserError(f"{what} must be a non-zero vector of 3 numbers, got {axis!r}")
    a = a / np.linalg.norm(a)
    return (float(a[0]), float(a[1]), float(a[2]))


def make_template(keypoints: Sequence[Keypoint], demo_pose: np.ndarray,
                  suggestions: Sequence[tuple[str, str]] | None = None,
                  previous: Template | None = None, tol_mm: float = 2.0, tol_deg: float = 2.0,
                  thumb_axis=None, classes_file: str | None = None,
                  classes: dict[str, InteractionClass] | None = None,
                  until: int | None = None) -> Template:
    """A template from proposed keypoints and the demo's poses. Classes: a keypoint at the same
    sample as one of ``previous`` whose class the operator changed (it differs from its
    suggestion) keeps that class (the tag survives a re-proposal); others take their suggestion
    (``free`` without one)."""
    pose = np.asarray(demo_pose, dtype=float)
    n = len(pose)
    until = None if until is None or int(until) == n - 1 else int(until)
    validate_indices([kp.index for kp in keypoints], n, last=until)
    classes = classes if classes is not None else (
        previous.classes if previous is not None else load_classes(classes_file))
    # Only an operator's choice survives: a class equal to its old suggestion was never
    # changed, so the new suggestion (made with the new neighbours) replaces it.
    old = {kp.index: kp.class_name for kp in previous.keypoints
           if kp.class_name != kp.suggested_class} if previous else {}
    out = []
    for j, kp in enumerate(keypoints):
        sc, sr = suggestions[j] if suggestions else ("free", "")
        out.append(TemplateKeypoint(kp.index, kp.reason, old.get(kp.index, sc), sc, sr,
                                    pose[kp.index].copy()))
    axis = thumb_axis if thumb_axis is not None else (
        previous.thumb_axis if previous is not None else DEFAULT_THUMB_AXIS)
    if classes_file is None and previous is not None:
        classes_file = previous.classes_file
    return Template(n, out, float(tol_mm), float(tol_deg), _unit_axis(axis), classes_file,
                    classes, until)


def template_to_dict(template: Template) -> dict:
    """The storage form (TOML-friendly: no None values) for ``Session.save_template``:
    ``schema_version``, ``demo_samples`` (length of the demo the indices point into),
    ``tolerance_mm``, ``tolerance_deg``, ``thumb_axis`` [3] (tool frame), ``classes_file`` (only
    with user classes), ``until`` (only with ``--until B``: the last keyframed sample) and
    ``keypoints``: a list of tables {index, reason, class,
    suggested_class, suggestion_reason, pose [x, y, z m, rx, ry, rz rad]}."""
    d: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "demo_samples": int(template.n_samples),
        "tolerance_mm": float(template.tol_mm),
        "tolerance_deg": float(template.tol_deg),
        "thumb_axis": [float(v) for v in template.thumb_axis],
    }
    if template.classes_file:
        d["classes_file"] = str(template.classes_file)
    if template.until is not None:
        d["until"] = int(template.until)
    kps = []
    for kp in template.keypoints:
        e = {"index": int(kp.index), "reason": kp.reason, "class": kp.class_name,
             "suggested_class": kp.suggested_class, "suggestion_reason": kp.suggestion_reason}
        if kp.pose is not None:
            e["pose"] = [float(v) for v in kp.pose]
        kps.append(e)
    d["keypoints"] = kps
    return d


def template_from_dict(d: Mapping, demo_pose: np.ndarray | None = None,
                       base_dir: str | Path | None = None,
                       classes: dict[str, InteractionClass] | None = None,
                       source: str = "template", n_samples: int | None = None) -> Template:
    """Validate and read a stored template. ``demo_pose`` (N, 6), when given, is the source of the
    keypoint poses (and its length must match ``demo_samples``); else the stored poses are used.
    ``n_samples``, when given, must match ``demo_samples`` too (a template of another recording is
    refused). ``classes_file`` is resolved against ``base_dir``. Errors name the field:
    FileFormatError(source, ..., column=FIELD)."""

    def bad(msg, col=None):
        return FileFormatError(source, msg, column=col)

    if not isinstance(d, Mapping):
        raise bad("a template must be a table")
    ver = d.get("schema_version")
    if ver != SCHEMA_VERSION:
        raise bad(f"schema_version {ver!r} is not supported (this teachtool reads "
                  f"{SCHEMA_VERSION})", "schema_version")
    n = d.get("demo_samples")
    if not isinstance(n, int) or isinstance(n, bool) or n < 2:
        raise bad(f"demo_samples must be a whole number >= 2, got {n!r}", "demo_samples")
    if n_samples is not None and int(n_samples) != n:
        raise bad(f"demo_samples is {n} but the demonstration has {n_samples} samples: the "
                  "template belongs to another recording; propose keypoints again", "demo_samples")
    if demo_pose is not None and len(demo_pose) != n:
        raise bad(f"demo_samples is {n} but the demonstration has {len(demo_pose)} samples: the "
                  "template belongs to another recording; propose keypoints again", "demo_samples")
    tol = {}
    for key in ("tolerance_mm", "tolerance_deg"):
        v = d.get(key, 2.0)
        if not _is_num(v) or v <= 0:
            raise bad(f"{key} must be a positive number, got {v!r}", key)
        tol[key] = float(v)
    axis = d.get("thumb_axis", list(DEFAULT_THUMB_AXIS))
    try:
        axis = _unit_axis(axis if isinstance(axis, list) and all(_is_num(v) for v in axis)
                          else None)
    except UserError:
        raise bad(f"thumb_axis must be a non-zero list of 3 numbers, got {axis!r}",
                  "thumb_axis") from None
    until = d.get("until")
    if until is not None and (not isinstance(until, int) or isinstance(until, bool)
                              or not 1 <= until <= n - 1):
        raise bad(f"until must be a sample index within 1..{n - 1} (the last keyframed sample), "
                  f"got {until!r}", "until")
    if until == n - 1:
        until = None
    cfile = d.get("classes_file")
    if cfile is not None and not isinstance(cfile, str):
        raise bad(f"classes_file must be a path, got {cfile!r}", "classes_file")
    if classes is None:
        path = None
        if cfile:
            path = Path(cfile)
            if not path.is_absolute() and base_dir is not None and not path.exists():
                path = Path(base_dir) / path
        classes = load_classes(path)
    raw = d.get("keypoints")
    if not isinstance(raw, list) or not raw:
        raise bad("keypoints must be a non-empty list of tables", "keypoints")
    kps = []
    for j, e in enumerate(raw):
        where = f"keypoints[{j}]"
        if not isinstance(e, Mapping):
            raise bad(f"{where} must be a table", where)
        idx = e.get("index")
        if not isinstance(idx, int) or isinstance(idx, bool):
            raise bad(f"{where}.index must be a whole sample index, got {idx!r}", f"{where}.index")
        texts = {}
        for key in ("reason", "suggestion_reason"):
            v = e.get(key, "")
            if not isinstance(v, str):
                raise bad(f"{where}.{key} must be text, got {v!r}", f"{where}.{key}")
            texts[key] = v
        names = {}
        for key in ("class", "suggested_class"):
            v = e.get(key, "free")
            if not isinstance(v, str):
                raise bad(f"{where}.{key} must be a class name, got {v!r}", f"{where}.{key}")
            try:
                names[key] = resolve_class(v, classes).name
            except UserError as err:
                raise bad(f"{where}.{key}: {err}", f"{where}.{key}") from None
        pose = None
        if demo_pose is not None:
            pose = None  # filled below once the indices are validated
        elif "pose" in e:
            pv = e["pose"]
            if not isinstance(pv, list) or len(pv) != 6 or not all(_is_num(v) for v in pv):
                raise bad(f"{where}.pose must be 6 numbers (x, y, z m, rx, ry, rz rad)",
                          f"{where}.pose")
            pose = np.asarray(pv, dtype=float)
        kps.append(TemplateKeypoint(idx, texts["reason"], names["class"], names["suggested_class"],
                                    texts["suggestion_reason"], pose))
    try:
        validate_indices([kp.index for kp in kps], n, last=until)
    except UserError as err:
        raise bad(f"keypoints: {err}", "keypoints") from None
    if demo_pose is not None:
        dp = np.asarray(demo_pose, dtype=float)
        for kp in kps:
            kp.pose = dp[kp.index].copy()
    return Template(n, kps, tol["tolerance_mm"], tol["tolerance_deg"], axis, cfile, classes,
                    until)


# --------------------------------------------------------------------------- adaptation


def adapt(template: Template, taught, target, *more, object_offset_m=(0.0, 0.0, 0.0),
          lift_height_m: float | None = None, support: RestGeometry = DEFAULT_REST) -> np.ndarray:
    """Keypoint poses T = R + Δ (K, 6) for ``target`` where the demo used ``taught``:
    ``adapt(template, taught, target, object_offset_m=..., lift_height_m=...)``.

    dr = target.radius_m - taught.radius_m; ``object_offset_m`` (3,) is where the target sits
    relative to the taught object (base frame, m); ``lift_height_m`` is an extra lift height for
    classes with a lift gain (None: as taught); ``support`` the recess the objects rest in (for
    classes with a ``surface_point``). See ``interaction_classes`` for each coefficient.

    Also accepted: ``adapt(template, demo_pose, taught, target, ...)`` with the demonstration's
    poses (N, 6) as the source of R (the replay module calls it so)."""
    if isinstance(taught, ObjectSpec):
        R0 = template.poses
        rest = more
    else:
        demo_pose = np.asarray(taught, dtype=float)
        if not more:
            raise TypeError("adapt(template, demo_pose, taught, target, ...) needs both objects")
        rest = more[1:]
        if demo_pose.ndim != 2 or demo_pose.shape[1] != 6 or len(demo_pose) != template.n_samples:
            raise UserError(f"demo poses must have shape ({template.n_samples}, 6), got "
                            f"{demo_pose.shape}")
        R0 = demo_pose[template.indices].copy()
        taught, target = target, more[0]
    if len(rest) > 2:
        raise TypeError("adapt(template, taught, target, object_offset_m, lift_height_m)")
    if len(rest) >= 1:
        object_offset_m = rest[0]
    if len(rest) == 2:
        lift_height_m = rest[1]
    off = np.asarray(object_offset_m, dtype=float).reshape(-1)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise UserError(f"object offset must be 3 numbers (dx, dy, dz m), got {object_offset_m!r}")
    lift = 0.0 if lift_height_m is None else float(lift_height_m)
    if not math.isfinite(lift):
        raise UserError(f"lift height must be a number of metres, got {lift_height_m!r}")
    dr = float(target.radius_m - taught.radius_m)
    thumb = np.asarray(template.thumb_axis, dtype=float)
    out = R0.copy()
    prev_dp, prev_w = np.zeros(3), np.zeros(3)
    for j, kp in enumerate(template.keypoints):
        c = resolve_class(kp.class_name, template.classes)
        rot = Rotation.from_rotvec(R0[j, 3:])
        # A holding keypoint keeps the grip of the one before: the object sits in the hand
        # where it sat there, so the hand keeps that keypoint's change for the object's size
        # (the object's position is each class's own offset_gain, not inherited twice).
        dp = prev_dp.copy() if c.holds else np.zeros(3)
        w = prev_w.copy() if c.holds else np.zeros(3)
        dp = dp + dr * (c.dr_thumb * rot.apply(thumb) + rot.apply(np.asarray(c.dr_tool))
                        + np.asarray(c.dr_base))
        a = away_from_thumb(R0[j, 3:], thumb)
        if (c.flat_round_points is not None
                and is_flat_topped(taught) != is_flat_topped(target)):
            # Another kind of object: the corresponding points, each on its own object.
            p_round = c.flat_round_points[1]
            # An upright cylinder's round top has a point of its own (interaction_classes).
            p_flat = c.flat_point_for(taught if is_flat_topped(taught) else target)
            p_taught, p_target = ((p_flat, p_round) if is_flat_topped(taught)
                                  else (p_round, p_flat))
            dp = dp + (surface_point_m(target, p_target, a, support)
                       - surface_point_m(taught, p_taught, a, support))
        elif c.surface_point is not None:
            point = c.surface_point
            if (c.surface_point_smaller is not None
                    and half_width_m(target, a) < half_width_m(taught, a)):
                point = c.surface_point_smaller
            dp = dp + surface_point_delta(taught, target, point, a, support)
        prev_dp = dp.copy()
        dp = dp + np.asarray(c.offset_gain) * off
        dp[2] += c.lift_gain * lift
        out[j, :3] = R0[j, :3] + dp
        w = w + dr * (np.asarray(c.rot_tool_per_m) + c.rot_thumb_per_m * thumb)
        prev_w = w
        if np.any(w):
            new = (rot * Rotation.from_rotvec(w)).as_rotvec()
            # Keep the same branch of the rotation vector as the taught pose (near 180 degrees
            # scipy may return the equivalent vector of opposite sign).
            out[j, 3:] = unwrap_rotvec(np.vstack([R0[j, 3:], new]))[1]
    return out
