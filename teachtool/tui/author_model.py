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
    ``keypoints.Keypoint`` (index, reason); ``classes`` one interaction class name (or None) per
    keypoint; ``cursor`` a sample index."""

    t_s: np.ndarray
    pose: np.ndarray
    skin: np.ndarray
    keypoints: list = field(default_factory=list)
    classes: list = field(default_factory=list)
    cursor: int = 0
    dirty: bool = False
    activity: np.ndarray | None = None  # (N,) aggregate skin activity, noise units
    speed_m_s: np.ndarray | None = None  # (N,) wrist speed, m/s
    extra: dict = field(default_factory=dict)  # template fields we keep but do not edit

    # --- construction -----------------------------------------------------------------------

    @classmethod
    def from_session(cls, session) -> "AuthorModel":
        rec = session.load_demo()
        if len(rec) < 2:
            raise UserError(f"session {session.name!r}: the demonstration has {len(rec)} "
                            "samples; record one first (Teach screen)")
        m = cls(np.asarray(rec.t_s, float), np.asarray(rec.pose, float),
                np.asarray(rec.skin, float))
        m._analyse()
        tdict = session.load_template()
        if tdict:
            m.load_dict(tdict)
        return m

    def _analyse(self) -> None:
        act = kpmod.skin_activity(self.t_s, self.skin)
        mo = kpmod.wrist_motion(self.t_s, self.pose)
        self.activity = np.asarray(act.aggregate, float)
        self.speed_m_s = np.asarray(mo.speed_m_s, float)

    @property
    def n(self) -> int:
        return len(self.t_s)

    # --- template dict ------------------------------------------------------------------------

    def load_dict(self, tdict: dict) -> None:
        """Take keypoints and classes from a saved template (validated by the template module)."""
        from teachtool.template import template_from_dict

        template_from_dict(tdict, n_samples=self.n)  # raises with the field that is wrong
        kps = tdict.get("keypoints", [])
        self.keypoints = [kpmod.Keypoint(int(k["index"]), str(k.get("reason", "")))
                          for k in kps]
        self.classes = [k.get("class") or None for k in kps]
        self.extra = {k: v for k, v in tdict.items() if k != "keypoints"}
        self.dirty = False

    def to_dict(self) -> dict:
        """The template as the session stores it (``template.toml``)."""
        from teachtool.template import template_from_dict

        d = dict(self.extra)
        d["keypoints"] = [
            {"index": int(kp.index), "reason": kp.reason,
             **({"class": c} if c else {})}
            for kp, c in zip(self.keypoints, self.classes)
        ]
        template_from_dict(d, n_samples=self.n)  # the same check a reader will make
        return d

    def save(self, session) -> None:
        session.save_template(self.to_dict())
        self.dirty = False

    # --- proposal and edits ------------------------------------------------------------------

    def propose(self, k: int | None) -> kpmod.Proposal:
        """Replace the keypoints by a proposal (k segments, or automatic when None); classes are
        re-suggested from the sensor context."""
        prop = kpmod.propose_keypoints(self.t_s, self.pose, self.skin, k=k)
        self.keypoints = list(prop.keypoints)
        self.classes = self.suggest_classes(prop)
        self.dirty = True
        return prop

    def suggest_classes(self, proposal=None) -> list:
        from teachtool import template as tmod

        fn = getattr(tmod, "suggest_classes", None)
        if fn is None:
            return [None] * len(self.keypoints)
        try:
            out = fn(self.t_s, self.pose, self.skin, [kp.index for kp in self.keypoints])
        except TypeError:
            out = fn(proposal) if proposal is not None else [None] * len(self.keypoints)
        return [getattr(c, "name", c) for c in out]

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

    def add(self) -> int:
        """Add a keypoint at the cursor. Returns its position."""
        self._need_keypoints()
        new = kpmod.add_keypoint(self.keypoints, self.cursor, self.n)
        pos = [kp.index for kp in new].index(self.cursor)
        self.classes.insert(pos, None)
        self.keypoints = new
        self.dirty = True
        return pos

    def remove(self) -> int:
        """Remove the selected keypoint. Returns the sample it was at."""
        self._need_keypoints()
        pos = self.selected()
        new = kpmod.remove_keypoint(self.keypoints, pos, self.n)
        at = self.keypoints[pos].index
        del self.classes[pos]
        self.keypoints = new
        self.dirty = True
        return at

    def nudge(self, delta: int) -> int:
        """Move the selected keypoint by ``delta`` samples (the cursor follows). Returns the new
        sample index."""
        self._need_keypoints()
        pos = self.selected()
        self.keypoints = kpmod.nudge_keypoint(self.keypoints, pos, delta, self.n)
        self.cursor = self.keypoints[pos].index
        self.dirty = True
        return self.cursor

    def tag(self, cls_name: str | None) -> int:
        """Give the selected keypoint an interaction class. Returns its position."""
        self._need_keypoints()
        pos = self.selected()
        self.classes[pos] = cls_name
        self.dirty = True
        return pos

    # --- what the screen shows ----------------------------------------------------------------

    def errors(self) -> tuple[float, float]:
        """(max position error mm, max rotation error degrees) of interpolating the keypoints."""
        if len(self.keypoints) < 2:
            return (float("nan"), float("nan"))
        return kpmod.max_error(self.t_s, self.pose, [kp.index for kp in self.keypoints])

    def segment_errors_mm(self) -> list[float]:
        """Per keypoint: the largest position error (mm) on the segment ending at it."""
        if len(self.keypoints) < 2:
            return [float("nan")] * len(self.keypoints)
        idx = [kp.index for kp in self.keypoints]
        pe, _ = kpmod.interpolation_error(self.t_s, self.pose, idx)
        out = [0.0]
        for a, b in zip(idx[:-1], idx[1:]):
            out.append(float(pe[a - idx[0]:b - idx[0] + 1].max() * 1000.0))
        return out

    def adapted(self, taught, target, offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Keypoint poses (K, 6) of the template adapted to ``target`` (ObjectSpec) placed at
        ``offset_m`` from the taught position (T = R + Δ)."""
        from teachtool.template import adapt, template_from_dict

        tpl = template_from_dict(self.to_dict(), n_samples=self.n)
        return np.asarray(adapt(tpl, self.pose, taught, target,
                                object_offset_m=tuple(float(v) for v in offset_m)), float)
