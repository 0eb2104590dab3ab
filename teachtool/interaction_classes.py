"""Interaction classes: how a keypoint of a template adapts (Δ) to an object other than the one
taught (T = R + Δ; the templates themselves are ``teachtool.template``).

An *interaction class* says how a keypoint's pose changes (Δ) when the object differs from the
one taught. The original lab code hand-wrote each rule ("thumb contact: +dr toward the thumb");
here a class is data, a handful of coefficients (all default 0):

- ``offset_gain`` (3,): Δp += gain ⊙ object offset (base frame, m). 1 = follow the object.
- ``dr_thumb``: Δp += dr_thumb · dr · (R · thumb_axis): metres along the thumb direction per metre
  of radius change ``dr = target.radius_m - taught.radius_m`` (ObjectSpec.radius_m: sphere and
  cylinder radius, box half-width). ``thumb_axis`` is a unit vector in the *tool* frame carried by
  the template (default +y of the tool frame, ``DEFAULT_THUMB_AXIS``); R is the keypoint's tool
  rotation, so "toward the thumb" turns with the hand.
- ``dr_tool`` (3,): Δp += dr · (R · v), a direction in the tool frame.
- ``dr_base`` (3,): Δp += dr · v, a direction in the base frame (e.g. (0, 0, 1): a bigger sphere
  resting on the plate has its centre higher by dr).
- ``rot_tool_per_m`` (3,): rotation vector in the tool frame per metre of dr (rad/m):
  R' = R · exp(dr · w) (post-multiplied: about the hand's own axes).
- ``rot_thumb_per_m``: rad per metre of dr about the thumb axis.
- ``lift_gain``: Δz += lift_gain · lift height (m, the extra height asked for; none = as taught).
- ``surface_point`` (2,) or absent: the point of the object the keypoint keeps its pose relative
  to, in the object's half extents from its centre, (s_a away from the thumb, s_z up): Δp +=
  how far that point moves when the object's size changes as it rests in the recess
  (``teachtool.object_geometry``): Δp = Δz_c·ẑ + s_a·Δw·a + s_z·Δh2·ẑ, with z_c the centre's rest
  height (a sphere on the recess ring: z_c = z_p + t + sqrt((r + t)² − ρ²)), w the half width
  along a, the horizontal direction from the thumb to the fingertips, h2 the half height (m).
  For a sphere (sin θ, cos θ) is the point at polar angle θ from its top: (0, 1) the top,
  (−1, 0) the flank facing the thumb.
- ``surface_point_smaller`` (2,) or absent: the point followed instead when the object is
  smaller than the taught one (its half width along a shrinks): a grasp between the thumb and
  the fingers is limited by the side that loses the object, the fingers' side when it grows and
  the thumb's when it shrinks.
- ``flat_round_points`` [[s_a, s_z], [s_a, s_z]] or absent: when the object changes between a
  flat-topped one (box, upright cylinder) and a round one (sphere), the first point (on the
  flat-topped object) and the second (on the round one) correspond, and Δp is the move from the
  taught object's point to the target's (instead of ``surface_point``).
- ``cylinder_point`` [s_a, s_b, s_z] or absent: the flat-topped point of ``flat_round_points``
  used instead when that object is an upright cylinder, whose top is round: s_b half widths
  across the hand (b = ẑ × a, on the twin's hand the index finger's side; negative: towards the
  middle finger).
- ``cylinder_pinch_point`` [s_a, s_b, s_z] and ``cylinder_pinch_below_m`` (m), or absent: the
  point used instead of ``cylinder_point`` for a cylinder narrower than that diameter. A hand
  whose index and middle finger sit either side of the thumb's plane meets a round top off
  its pinch line, where it is shorter; on a narrow one too short for both, moved across the
  hand, the index presses it near its middle and the middle finger passes beyond its rim: a
  pinch between the thumb and the index (BENCHMARKS.md, "Template adaptation").
- ``holds``: the hand holds the object as it was holding it at the keypoint before: this
  keypoint starts from that keypoint's Δ for the object's size (position and rotation; not its
  offset and lift terms), then adds its own terms.

Built-in classes are in ``teachtool/data/classes.toml``; user classes come from a TOML file of the
same format (``--classes FILE``), may start from a built-in (``like = "thumb_contact"``) and are
validated with file, line and field in the message.

Core module: must not import torch, MuJoCo or Textual.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from teachtool.errors import FileFormatError, UserError

#: Class names accepted as another name of a class.
ALIASES = {"none": "free"}

_VEC_FIELDS = ("offset_gain", "dr_tool", "dr_base", "rot_tool_per_m")
_NUM_FIELDS = ("dr_thumb", "rot_thumb_per_m", "lift_gain", "cylinder_pinch_below_m")
_PAIR_FIELDS = ("surface_point", "surface_point_smaller")
_BOOL_FIELDS = ("holds",)
_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class InteractionClass:
    """How a keypoint adapts to a different object (see the module docstring for each field;
    metres, radians, per metre of radius change)."""

    name: str
    description: str = ""
    offset_gain: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dr_thumb: float = 0.0
    dr_tool: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dr_base: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rot_tool_per_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rot_thumb_per_m: float = 0.0
    lift_gain: float = 0.0
    surface_point: tuple[float, float] | None = None
    surface_point_smaller: tuple[float, float] | None = None
    flat_round_points: tuple[tuple[float, float], tuple[float, float]] | None = None
    cylinder_point: tuple[float, float, float] | None = None
    cylinder_pinch_point: tuple[float, float, float] | None = None
    cylinder_pinch_below_m: float = 0.0
    holds: bool = False
    #: Where it was defined: "built-in" or "FILE:LINE".
    source: str = "built-in"

    def flat_point_for(self, obj) -> tuple | None:
        """The flat-topped point of ``flat_round_points`` for ``obj`` (an ObjectSpec): the
        cylinder's own point on an upright cylinder (the pinch point below its diameter), else
        the flat point."""
        if self.flat_round_points is None:
            return None
        if obj.shape == "cylinder":
            if (self.cylinder_pinch_point is not None
                    and 2 * obj.radius_m < self.cylinder_pinch_below_m):
                return self.cylinder_pinch_point
            if self.cylinder_point is not None:
                return self.cylinder_point
        return self.flat_round_points[0]

    def effect(self) -> str:
        """What the class does, in words (for ``teachtool classes``)."""
        parts = []
        if self.holds:
            parts.append("keeps the grip of the keypoint before (its Δ)")
        g = self.offset_gain
        if any(g):
            parts.append("follows the object's position" if g == (1.0, 1.0, 1.0)
                         else f"follows the object's offset x{g[0]:g}, y{g[1]:g}, z{g[2]:g}")
        if self.surface_point is not None:
            sp = self.surface_point
            # Which geometric quantities the point's move is made of (object_geometry).
            pts = [sp] + ([self.surface_point_smaller]
                          if self.surface_point_smaller is not None else [])
            qty = "centre rest height" + (", half width" if any(p[0] for p in pts) else "") + \
                (", half height" if any(p[1] for p in pts) else "")
            if self.surface_point_smaller is not None:
                parts.append(f"keeps to the {_short(sp)} of a larger object, the "
                             f"{_short(self.surface_point_smaller)} of a smaller one ({qty})")
            else:
                parts.append(f"keeps to the {_short(sp)} as the size changes ({qty})")
        if self.flat_round_points is not None:
            f, r = self.flat_round_points
            parts.append(f"round ↔ flat-topped object: the {_short(r)} ↔ the "
                         f"{_short(f, flat=True)}")
            if self.cylinder_point is not None:
                parts.append(f"upright cylinder: the point {_triple(self.cylinder_point)} "
                             f"(centre rest height, radius, half height)")
            if self.cylinder_pinch_point is not None:
                s_b = self.cylinder_pinch_point[1]
                side = "towards the middle finger" if s_b < 0 else "towards the index finger"
                parts.append(f"one under {1000 * self.cylinder_pinch_below_m:g} mm across: "
                             f"{_triple(self.cylinder_pinch_point)}, {abs(s_b):g} radius "
                             f"across the hand {side} (a pinch between the thumb and the "
                             f"index)")
        if self.dr_thumb:
            sign = "toward" if self.dr_thumb > 0 else "away from"
            mag = abs(self.dr_thumb)
            parts.append(f"moves {sign} the thumb by {'' if mag == 1 else f'{mag:g}·'}dr")
        if any(self.dr_tool):
            parts.append("moves by dr·({:g}, {:g}, {:g}) in the tool frame".format(*self.dr_tool))
        if any(self.dr_base):
            parts.append("moves by dr·({:g}, {:g}, {:g}) in the base frame".format(*self.dr_base))
        if self.rot_thumb_per_m:
            parts.append(f"turns about the thumb axis by {self.rot_thumb_per_m:g} rad per m of dr "
                         f"({math.degrees(self.rot_thumb_per_m * 0.005):.2f}° for +5 mm)")
        if any(self.rot_tool_per_m):
            w = self.rot_tool_per_m
            parts.append("turns by ({:g}, {:g}, {:g}) rad per m of dr about the tool axes "
                         "({:.2f}° for +5 mm)".format(*w, math.degrees(np.linalg.norm(w) * 0.005)))
        if self.lift_gain:
            parts.append("rises by the lift height" if self.lift_gain == 1.0
                         else f"rises by {self.lift_gain:g}× the lift height")
        return "; ".join(parts) if parts else "kept as taught"


def _line_of(lines: list[str], name: str | None, key: str | None) -> int | None:
    """Line number (1-based) of ``key`` inside the table ``[classes.NAME]`` (or of the table)."""
    start = None
    if name is not None:
        hdr = re.compile(r"^\s*\[\s*classes\s*\.\s*\"?" + re.escape(name) + r"\"?\s*\]")
        for i, ln in enumerate(lines):
            if hdr.match(ln):
                start = i
                break
        if start is None:
            return None
        if key is None:
            return start + 1
    begin = start + 1 if start is not None else 0
    kre = re.compile(r"^\s*" + re.escape(key) + r"\s*=") if key else None
    for i in range(begin, len(lines)):
        if start is not None and lines[i].lstrip().startswith("["):
            break
        if kre and kre.match(lines[i]):
            return i + 1
    return start + 1 if start is not None else None


def _parse_classes(text: str, path: str, base: Mapping[str, InteractionClass] | None
                   ) -> dict[str, InteractionClass]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        raise FileFormatError(path, f"not valid TOML: {e}", line=int(m.group(1)) if m else None
                              ) from None
    lines = text.splitlines()
    unknown_top = set(data) - {"classes"}
    if unknown_top:
        k = sorted(unknown_top)[0]
        kre = re.compile(r"^\s*(\[+\s*)?\"?" + re.escape(k) + r"\b")
        line = next((i + 1 for i, ln in enumerate(lines) if kre.match(ln)), None)
        raise FileFormatError(path, f"unknown top-level key {k!r}: put classes under "
                              "[classes.NAME] tables", line=line)
    tables = data.get("classes")
    if not isinstance(tables, dict) or not tables:
        raise FileFormatError(path, "no classes: expected one or more [classes.NAME] tables")
    known = {f.name for f in fields(InteractionClass)} - {"name", "source"} | {"like"}
    out: dict[str, InteractionClass] = {}
    for name, tab in tables.items():
        line = _line_of(lines, name, None)
        if not _NAME_RE.match(name):
            raise FileFormatError(path, f"class name {name!r} must be lower case letters, digits "
                                  "and _ (starting with a letter)", line=line)
        if not isinstance(tab, dict):
            raise FileFormatError(path, f"classes.{name} must be a table", line=line)
        for key in tab:
            if key not in known:
                raise FileFormatError(path, f"unknown field {key!r} in class {name!r}; fields "
                                      f"are: {', '.join(sorted(known))}",
                                      line=_line_of(lines, name, key), column=key)
        kw: dict[str, Any] = {}
        if "like" in tab:
            like = tab["like"]
            pool = dict(base or {})
            pool.update(out)
            like_name = ALIASES.get(like, like) if isinstance(like, str) else like
            if not isinstance(like, str) or like_name not in pool:
                raise FileFormatError(path, f"class {name!r}: like = {like!r} is not a known "
                                      f"class ({', '.join(sorted(pool))})",
                                      line=_line_of(lines, name, "like"), column="like")
            src = pool[like_name]
            kw = {f.name: getattr(src, f.name) for f in fields(InteractionClass)
                  if f.name not in ("name", "source")}
        for key, val in tab.items():
            if key == "like":
                continue
            kline = _line_of(lines, name, key)
            if key == "description":
                if not isinstance(val, str):
                    raise FileFormatError(path, f"class {name!r}: description must be text",
                                          line=kline, column=key)
                kw[key] = val
            elif key in _VEC_FIELDS:
                if (not isinstance(val, list) or len(val) != 3
                        or not all(_is_num(v) for v in val)):
                    raise FileFormatError(path, f"class {name!r}: {key} must be a list of 3 "
                                          f"numbers, got {val!r}", line=kline, column=key)
                kw[key] = tuple(float(v) for v in val)
            elif key in _PAIR_FIELDS:
                if (not isinstance(val, list) or len(val) != 2
                        or not all(_is_num(v) for v in val)):
                    raise FileFormatError(path, f"class {name!r}: {key} must be a list of 2 "
                                          f"numbers (away from the thumb, up; in half extents), "
                                          f"got {val!r}", line=kline, column=key)
                kw[key] = (float(val[0]), float(val[1]))
            elif key == "flat_round_points":
                if (not isinstance(val, list) or len(val) != 2
                        or not all(isinstance(p, list) and len(p) == 2
                                   and all(_is_num(v) for v in p) for p in val)):
                    raise FileFormatError(path, f"class {name!r}: {key} must be two points "
                                          f"[[s_a, s_z] on a flat-topped object, [s_a, s_z] on a "
                                          f"round one], got {val!r}", line=kline, column=key)
                kw[key] = tuple((float(p[0]), float(p[1])) for p in val)
            elif key in ("cylinder_point", "cylinder_pinch_point"):
                if (not isinstance(val, list) or len(val) != 3
                        or not all(_is_num(v) for v in val)):
                    raise FileFormatError(path, f"class {name!r}: {key} must be a list of 3 "
                                          f"numbers [s_a away from the thumb, s_b across the "
                                          f"hand, s_z up; in half extents], got {val!r}",
                                          line=kline, column=key)
                kw[key] = tuple(float(v) for v in val)
            elif key in _BOOL_FIELDS:
                if not isinstance(val, bool):
                    raise FileFormatError(path, f"class {name!r}: {key} must be true or false, "
                                          f"got {val!r}", line=kline, column=key)
                kw[key] = val
            elif key in _NUM_FIELDS:
                if not _is_num(val):
                    raise FileFormatError(path, f"class {name!r}: {key} must be a number, got "
                                          f"{val!r}", line=kline, column=key)
                if key == "cylinder_pinch_below_m" and val < 0:
                    raise FileFormatError(path, f"class {name!r}: {key} is a diameter in "
                                          f"metres, 0 or more (0: no cylinder is pinched), got "
                                          f"{val!r}", line=kline, column=key)
                kw[key] = float(val)
        if "surface_point" in tab:
            # A class that names its own point follows it both ways and across shapes, not the
            # points of the class it is like (unless it names those too).
            if "surface_point_smaller" not in tab:
                kw["surface_point_smaller"] = None
            if "flat_round_points" not in tab:
                kw["flat_round_points"] = None
            for k in ("cylinder_point", "cylinder_pinch_point"):
                if k not in tab:
                    kw[k] = None
        out[name] = InteractionClass(name=name, source=f"{path}:{line}" if line else path, **kw)
    return out


def _triple(point) -> str:
    """(s_a, s_b, s_z) as text: '(0.5, 0, 1)'."""
    return "(" + ", ".join(f"{v:g}" for v in point) + ")"


def _short(point, flat: bool = False) -> str:
    """``surface_point_words`` without "the object's" (it reads after "the")."""
    text = surface_point_words(point, flat)
    if text.startswith("the point "):  # "the point ... the object's bottom": keep its object
        return text.removeprefix("the ")
    return text.replace("the object's ", "").replace("its ", "")


def surface_point_words(point, flat: bool = False) -> str:
    """A surface point (s_a, s_z) in words, e.g. "the point 20° from the top away from the thumb
    (0.34, 0.94)"; ``flat``: of a flat-topped object (box, cylinder), whose top has edges."""
    s_a, s_z = float(point[0]), float(point[1])
    if flat and s_z == 1.0 and abs(s_a) == 1.0:
        return (f"its top edge {'away from' if s_a > 0 else 'towards'} the thumb "
                f"({s_a:g}, {s_z:g})")
    if s_z <= -1.0:
        # Below the object: calibrated points that move down by a multiple of the half height
        # (the hand reaching lower on a larger object), not points of its surface; with s_a,
        # also along the hand by a multiple of the half width.
        below = -s_z - 1
        where = ("the object's bottom" if below == 0 else
                 f"the point {below:g} half height{'s' if below != 1 else ''} below the "
                 "object's bottom")
        if s_a != 0.0:
            where += (f", {abs(s_a):g} half width{'s' if abs(s_a) != 1 else ''} "
                      f"{'away from' if s_a > 0 else 'towards'} the thumb")
        return f"{where} ({s_a:g}, {s_z:g})"
    if abs(s_a) > 1.0:
        # Beside the object: a calibrated point beyond a flank (the hand reaching further for
        # a smaller object), and above or below the centre's height.
        flank = "flank facing the thumb" if s_a < 0 else "far flank"
        beyond = abs(s_a) - 1
        where = (f"the point {beyond:g} half width{'s' if beyond != 1 else ''} beyond the "
                 f"object's {flank}")
        if s_z:
            where += (f", {abs(s_z):g} half height{'s' if abs(s_z) != 1 else ''} "
                      f"{'below' if s_z < 0 else 'above'} its centre")
        return f"{where} ({s_a:g}, {s_z:g})"
    ang = math.degrees(math.atan2(s_a, s_z))
    if abs(ang) < 0.5:
        where = "the object's top"
    elif abs(abs(ang) - 90) < 0.5 and s_a < 0:
        where = "the object's flank facing the thumb"
    elif abs(abs(ang) - 90) < 0.5:
        where = "the object's far flank"
    else:
        where = (f"the point {abs(ang):.0f}° from the top "
                 f"{'away from' if s_a > 0 else 'towards'} the thumb")
    return f"{where} ({s_a:g}, {s_z:g})"


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def builtin_classes() -> dict[str, InteractionClass]:
    """The built-in classes (``teachtool/data/classes.toml``): approach, finger_contact,
    thumb_contact, reorient, lift, carry, release, free (alias: none)."""
    text = resources.files("teachtool").joinpath("data/classes.toml").read_text(encoding="utf-8")
    cls = _parse_classes(text, "teachtool/data/classes.toml", None)
    return {k: InteractionClass(**{**v.__dict__, "source": "built-in"}) for k, v in cls.items()}


def load_classes(path: str | Path | None = None) -> dict[str, InteractionClass]:
    """Built-in classes, plus (and overridden by) the classes of a user TOML file."""
    classes = builtin_classes()
    if path is None:
        return classes
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{p}: classes file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise FileFormatError(p, f"cannot read classes file: {e}") from None
    classes.update(_parse_classes(text, str(p), classes))
    return classes


def resolve_class(name: str, classes: Mapping[str, InteractionClass]) -> InteractionClass:
    """The class called ``name`` (aliases allowed); UserError listing the known ones if none."""
    key = ALIASES.get(str(name).strip().lower(), str(name).strip().lower())
    if key not in classes:
        raise UserError(f"unknown interaction class {name!r}; known classes: "
                        f"{', '.join(sorted(classes))}")
    return classes[key]
