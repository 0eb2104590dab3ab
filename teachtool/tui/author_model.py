"""What the Author screen edits, without Textual: the demonstration, its keypoints with reasons
and interaction classes, the cursor, and whether anything is unsaved.

Keypoint proposal and editing rules come from ``teachtool.keypoints``; interaction classes,
their suggestions, adaptation and the template file format from ``teachtool.template``. This
module only keeps the state consistent (classes follow their keypoint when it moves or another
one is removed) and converts to/from the session's template dict.

Must not import Textual, torch or MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from teachtool.errors import UserError
from teachtool import keypoints as kpmod


@dataclass
class AuthorModel:
    """The session's demonstration and the template being authored.

    ``t_s`` (N,) s, ``pose`` (N, 6) m/rad, ``skin`` (N, 32) counts; ``keypoints`` a list of
    ``keypoints.Keypoint`` (index, reason); ``classes`` one interaction class name per keypoint
    and ``suggestions`` the (class, reason) the template module suggests for it; ``cursor`` a
    sample index."""

    t_s: np.ndarray
    pose: np.ndarray
    skin: np.ndarray
    keypoints: list = field(default_factory=list)
    classes: list = field(default_factory=list)
    suggestions: list = field(default_factory=list)
    cursor: int = 0
    dirty: bool = False
    activity: np.ndarray | None = None  # (N,) aggregate skin activity, noise units
    speed_m_s: np.ndarray | None = None  # (N,) wrist speed, m/s
    tol_mm: float = 2.0
    tol_deg: float = 2.0
    thumb_axis: tuple | None = None
    classes_file: str | None = None
    class_table: dict | None = None  # name -> template.InteractionClass
    #: ``Session.template_stamp()`` of the template this model was read from (None: none).
    template_stamp: str | None = None
    #: B of --until B: keypoints cover 0..B and the replay plays the samples after B as
    #: recorded; None: the whole demonstration.
    until: int | None = None
    _act: object = None
    _motion: object = None

    # --- construction -----------------------------------------------------------------------

    @classmethod
    def from_session(cls, session) -> "AuthorModel":
        from teachtool.interaction_classes import load_classes
        from teachtool.template import template_from_dict

        rec = session.load_demo()
        if len(rec) < 2:
            raise UserError(f"session {session.name!r}: the demonstration has {len(rec)} "
                            "samples; record one first (Teach screen)")
        m = cls(np.asarray(rec.t_s, float), np.asarray(rec.pose, float),
                np.asarray(rec.skin, float))
        m._analyse()
        m.template_stamp = session.template_stamp()
        tdict = session.load_template()
        if tdict:
            tpl = template_from_dict(tdict, demo_pose=m.pose, base_dir=session.path,
                                     source=str(session.template_path))
            m._take(tpl)
        else:
            m.class_table = load_classes(None)
            # A new template's thumb direction is the rig's, as recorded with the demo (the
            # keypoints command does the same); without one, the template's default.
            axis = session.meta.get("thumb_axis")
            if isinstance(axis, list) and len(axis) == 3:
                m.thumb_axis = tuple(float(v) for v in axis)
        return m

    def _analyse(self) -> None:
        self._act = kpmod.skin_activity(self.t_s, self.skin)
        self._motion = kpmod.wrist_motion(self.t_s, self.pose)
        self.activity = np.asarray(self._act.aggregate, float)
        self.speed_m_s = np.asarray(self._motion.speed_m_s, float)

    def _take(self, tpl) -> None:
        self.keypoints = [kpmod.Keypoint(kp.index, kp.reason) for kp in tpl.keypoints]
        self.classes = [kp.class_name for kp in tpl.keypoints]
        self.suggestions = [(kp.suggested_class, kp.suggestion_reason) for kp in tpl.keypoints]
        self.tol_mm, self.tol_deg = tpl.tol_mm, tpl.tol_deg
        self.thumb_axis = tpl.thumb_axis
        self.classes_file = tpl.classes_file
        self.class_table = tpl.classes
        self.until = tpl.until
        self.dirty = False

    @property
    def n(self) -> int:
        return len(self.t_s)

    @property
    def last(self) -> int:
        """The last keyframed sample (B, or the demonstration's last sample)."""
        return self.n - 1 if self.until is None else int(self.until)

    # --- template -----------------------------------------------------------------------------

    def template(self):
        """The template as ``teachtool.template.Template`` (keypoint poses from the demo)."""
        from teachtool.template import DEFAULT_THUMB_AXIS, Template, TemplateKeypoint

        if not self.keypoints:
            raise UserError("no keypoints yet: press p to propose them")
        kps = [TemplateKeypoint(kp.index, kp.reason, c, s[0], s[1], self.pose[kp.index].copy())
               for kp, c, s in zip(self.keypoints, self.classes, self.suggestions)]
        return Template(self.n, kps, self.tol_mm, self.tol_deg,
                        self.thumb_axis or DEFAULT_THUMB_AXIS, self.classes_file,
                        self.class_table, self.until)

    def to_dict(self) -> dict:
        """The template as the session stores it (``template.toml``)."""
        from teachtool.template import template_from_dict, template_to_dict

        d = template_to_dict(self.template())
        template_from_dict(d, demo_pose=self.pose, classes=self.class_table)  # as a reader will
        return d

    def save(self, session) -> None:
        """Save to the session, unless its template was changed elsewhere since it was read
        (UserError: the other change is not overwritten)."""
        with session.locked():
            session.save_template(self.to_dict(), expect_stamp=self.template_stamp)
            self.template_stamp = session.template_stamp()
        self.dirty = False

    def class_names(self) -> list[tuple[str, str]]:
        """(name, description) of every interaction class available to this template."""
        return [(c.name, c.description or c.effect()) for c in self.class_table.values()]

    # --- proposal and edits ------------------------------------------------------------------

    def _suggest(self) -> list[tuple[str, str]]:
        from teachtool.class_suggestions import suggest_classes

        return list(suggest_classes(self.t_s, self.pose, [kp.index for kp in self.keypoints],
                                    self._act, self._motion, classes=self.class_table))

    def _resuggest(self, keep: dict[int, str]) -> None:
        """Suggestions for the current keypoints; a keypoint keeps the class in ``keep`` (sample
        index -> class) when it has one there, else takes its suggestion."""
        self.suggestions = self._suggest()
        self.classes = [keep.get(kp.index, s[0])
                        for kp, s in zip(self.keypoints, self.suggestions)]

    def propose(self, k: int | None) -> kpmod.Proposal:
        """Replace the keypoints by a proposal (k segments, or automatic when None). A new
        keypoint at a sample that was already a keypoint keeps the class it had (an operator's
        tag survives a re-proposal); the others take the suggested class."""
        prop = kpmod.propose_keypoints(self.t_s, self.pose, self.skin, k=k, until=self.until)
        old = {kp.index: c for kp, c in zip(self.keypoints, self.classes)}
        self.keypoints = list(prop.keypoints)
        self._resuggest(old)
        self.dirty = True
        return prop

    def selected(self) -> int | None:
        """Position of the keypoint nearest the cursor (None without keypoints)."""
        if not self.keypoints:
            return None
        idx = np.asarray([kp.index for kp in self.keypoints])
        return int(np.argmin(np.abs(idx - self.cursor)))

    def move_cursor(self, delta: int) -> None:
        self.cursor = int(max(0, min(self.n - 1, self.cursor + int(delta))))

    def jump(self, direction: int) -> None:
        """Cursor to the next (+1) or previous (-1) keypoint."""
        idx = [kp.index for kp in self.keypoints]
        if direction > 0:
            nxt = [i for i in idx if i > self.cursor]
            if nxt:
                self.cursor = nxt[0]
        else:
            prv = [i for i in idx if i < self.cursor]
            if prv:
                self.cursor = prv[-1]

    def _need_keypoints(self) -> None:
        if not self.keypoints:
            raise UserError("no keypoints yet: press p to propose them")

    def _by_index(self) -> dict[int, str]:
        return {kp.index: c for kp, c in zip(self.keypoints, self.classes)}

    def add(self) -> int:
        """Add a keypoint at the cursor (class: its suggestion). Returns its position."""
        self._need_keypoints()
        keep = self._by_index()
        self.keypoints = kpmod.add_keypoint(self.keypoints, self.cursor, self.n, last=self.until)
        self._resuggest(keep)
        self.dirty = True
        return [kp.index for kp in self.keypoints].index(self.cursor)

    def remove(self) -> int:
        """Remove the selected keypoint. Returns the sample it was at."""
        self._need_keypoints()
        pos = self.selected()
        keep = self._by_index()
        at = self.keypoints[pos].index
        self.keypoints = kpmod.remove_keypoint(self.keypoints, pos, self.n, last=self.until)
        self._resuggest(keep)
        self.dirty = True
        return at

    def nudge(self, delta: int) -> int:
        """Move the selected keypoint by ``delta`` samples; its class moves with it and the
        cursor follows. Returns the new sample index."""
        self._need_keypoints()
        pos = self.selected()
        keep = self._by_index()
        cls_ = self.classes[pos]
        self.keypoints = kpmod.nudge_keypoint(self.keypoints, pos, delta, self.n,
                                              last=self.until)
        keep[self.keypoints[pos].index] = cls_
        self._resuggest(keep)
        self.cursor = self.keypoints[pos].index
        self.dirty = True
        return self.cursor

    def set_until(self) -> int | None:
        """Make the cursor the end of the keyframed part (B): keypoints after it are dropped
        and the cursor sample becomes the last keypoint; the samples after it will replay as
        recorded. At the demonstration's last sample: the whole demonstration again. Returns
        the new B (None: whole)."""
        self._need_keypoints()
        b = int(self.cursor)
        if b < 1:
            raise UserError("the keyframed part must end after the first sample: move the "
                            "cursor right")
        keep = self._by_index()
        old_last = self.keypoints[-1].index
        kept = [kp for kp in self.keypoints if kp.index < b]
        if b == self.n - 1:
            reason = kpmod.LAST_REASON
        else:
            reason = (f"{kpmod.UNTIL_REASON} (until {b}): later samples replay as recorded")
        # The old end stays a keypoint when B moves later (it was a boundary the operator had).
        if old_last < b and old_last not in [kp.index for kp in kept]:
            kept.append(kpmod.Keypoint(old_last, "end of the keyframed part before"))
        self.keypoints = kept + [kpmod.Keypoint(b, reason)]
        self.until = None if b == self.n - 1 else b
        self._resuggest(keep)
        self.dirty = True
        return self.until

    def tag(self, cls_name: str) -> int:
        """Give the selected keypoint an interaction class (validated). Returns its position."""
        from teachtool.interaction_classes import resolve_class

        self._need_keypoints()
        pos = self.selected()
        self.classes[pos] = resolve_class(cls_name, self.class_table).name
        self.dirty = True
        return pos

    # --- what the screen shows ----------------------------------------------------------------

    def errors(self) -> tuple[float, float]:
        """(max position error mm, max rotation error degrees) of interpolating the keypoints."""
        if len(self.keypoints) < 2:
            return (float("nan"), float("nan"))
        b = self.last + 1  # after B the replay is the recording itself
        return kpmod.max_error(self.t_s[:b], self.pose[:b], [kp.index for kp in self.keypoints])

    def segment_errors_mm(self) -> list[float]:
        """Per keypoint: the largest position error (mm) on the segment ending at it."""
        if len(self.keypoints) < 2:
            return [float("nan")] * len(self.keypoints)
        idx = [kp.index for kp in self.keypoints]
        b = self.last + 1
        pe, _ = kpmod.interpolation_error(self.t_s[:b], self.pose[:b], idx)
        out = [0.0]
        for a, b in zip(idx[:-1], idx[1:]):
            out.append(float(pe[a - idx[0]:b - idx[0] + 1].max() * 1000.0))
        return out

    def adapted(self, taught, target, offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Keypoint poses (K, 6) of the template adapted to ``target`` (ObjectSpec) placed at
        ``offset_m`` from the taught position (T = R + Δ)."""
        from teachtool.template import adapt

        return np.asarray(adapt(self.template(), taught, target,
                                object_offset_m=tuple(float(v) for v in offset_m)), float)
