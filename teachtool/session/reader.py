"""The validating sample reader: demo.csv and a trial's samples.csv back into a ``Recording``,
with file, line and column in every error."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from teachtool.errors import FileFormatError
from teachtool.files import read_text
from teachtool.session.recording import (
    COUNT_MAX, COUNT_MIN, DEMO_COLUMNS, POSE_ABS_MAX, Recording,
)
from teachtool.types import N_CHANNELS, POSE_FIELDS


def read_samples_csv(path, extra_columns: Sequence[str] | None = None) -> Recording:
    """Read and validate a sample CSV (demo.csv or a trial's samples.csv).

    ``extra_columns``: the exact extra columns expected after s31; None accepts whatever extra
    columns the header names. Raises FileFormatError naming file, line and column for: a wrong
    header, a wrong field count, a non-number, counts outside 0..65535, a partly empty skin
    reading, n or t not strictly increasing. A final line with no line end is a torn write: it is
    dropped with a warning. Rows without skin read as NaN and are counted in ``warnings``."""
    path = Path(path)
    text = read_text(path)
    warnings: list[str] = []
    lines = text.split("\n")
    torn = lines[-1] != ""
    if torn:
        warnings.append(f"{path}:{len(lines)}: last line has no line end (torn write); "
                        "dropped it")
    lines = lines[:-1]  # the part after the final newline: empty, or a torn line
    if not lines:
        if torn:
            raise FileFormatError(path, "no complete header line", line=1)
        raise FileFormatError(path, "empty file (expected a header line)", line=1)
    header = [h.strip() for h in lines[0].rstrip("\r").split(",")]
    ncore = len(DEMO_COLUMNS)
    if header[:ncore] != DEMO_COLUMNS:
        for i, (got, want) in enumerate(zip(header, DEMO_COLUMNS)):
            if got != want:
                raise FileFormatError(path, f"header field {i + 1} is {got!r}, expected {want!r} "
                                      f"(header must start {','.join(DEMO_COLUMNS[:3])},...,s31)",
                                      line=1)
        raise FileFormatError(path, f"header has {len(header)} fields, expected at least "
                              f"{ncore} ({DEMO_COLUMNS[0]}..{DEMO_COLUMNS[-1]})", line=1)
    extras = header[ncore:]
    if extra_columns is not None and list(extra_columns) != extras:
        raise FileFormatError(path, f"header extra columns {extras} differ from the expected "
                              f"{list(extra_columns)}", line=1)
    if len(set(header)) != len(header):
        raise FileFormatError(path, "header names a column twice", line=1)
    width = len(header)
    rows = len(lines) - 1
    fast = _fast_parse(lines[1:], width, ncore, len(extras))
    if fast is not None:
        n_f, t_f, pose_f, skin_f, extra_f, no_skin_rows = fast
        if no_skin_rows:
            warnings.append(f"{path}: {len(no_skin_rows)} row(s) without a skin reading "
                            f"(lines {line_ranges([r + 2 for r in no_skin_rows])})")
        return Recording(n_f, t_f, pose_f, skin_f,
                         {c: extra_f[:, j].copy() for j, c in enumerate(extras)}, warnings)
    n = np.zeros(rows, dtype=np.int64)
    t = np.zeros(rows)
    pose = np.zeros((rows, 6))
    skin = np.full((rows, N_CHANNELS), np.nan)
    extra = np.full((rows, len(extras)), np.nan)
    no_skin: list[int] = []
    k = 0
    for i in range(1, len(lines)):
        lineno = i + 1
        line = lines[i].rstrip("\r")
        if not line.strip():
            raise FileFormatError(path, "empty line", line=lineno)
        parts = line.split(",")
        if len(parts) != width:
            raise FileFormatError(path, f"{len(parts)} fields, expected {width}", line=lineno)
        try:
            nv = int(parts[0])
        except ValueError:
            raise FileFormatError(path, f"not an integer: {parts[0]!r}", line=lineno, column="n")
        vals = [_num(path, lineno, header[j], parts[j]) for j in range(1, 8)]
        if any(v is None for v in vals):
            col = header[1 + vals.index(None)]
            raise FileFormatError(path, "empty value", line=lineno, column=col)
        for j, v in enumerate(vals[1:]):
            if abs(v) > POSE_ABS_MAX:
                raise FileFormatError(path, f"{v!r} is out of range (|value| <= {POSE_ABS_MAX})",
                                      line=lineno, column=POSE_FIELDS[j])
        sk = [_num(path, lineno, header[8 + j], parts[8 + j]) for j in range(N_CHANNELS)]
        present = [v is not None for v in sk]
        if all(present):
            for j, v in enumerate(sk):
                if not (COUNT_MIN <= v <= COUNT_MAX):
                    raise FileFormatError(path, f"{v!r} is outside the ADC range 0..65535 counts",
                                          line=lineno, column=f"s{j}")
            skin[k] = sk
        elif any(present):
            j = present.index(False)
            raise FileFormatError(path, "empty value in a skin reading (either all 32 skin "
                                  "fields or none)", line=lineno, column=f"s{j}")
        else:
            no_skin.append(lineno)
        for j, c in enumerate(extras):
            v = _num(path, lineno, c, parts[ncore + j])
            extra[k, j] = np.nan if v is None else v
        if k and nv <= n[k - 1]:
            raise FileFormatError(path, f"n={nv} does not increase (previous row n={n[k - 1]})",
                                  line=lineno, column="n")
        if k and vals[0] <= t[k - 1]:
            raise FileFormatError(path, f"t={vals[0]!r} does not increase (previous row "
                                  f"t={float(t[k - 1])!r})", line=lineno, column="t")
        n[k] = nv
        t[k] = vals[0]
        pose[k] = vals[1:]
        k += 1
    if no_skin:
        warnings.append(f"{path}: {len(no_skin)} row(s) without a skin reading "
                        f"(lines {line_ranges(no_skin)})")
    return Recording(n, t, pose, skin, {c: extra[:, j].copy() for j, c in enumerate(extras)},
                     warnings)


_EMPTY_FIELD = re.compile(r"(?:(?<=,)|^)(?=,|$)", re.M)


def _fast_parse(body: list[str], width: int, ncore: int, nextra: int):
    """Vectorised parse of well-formed rows; None when anything looks off, so the line-by-line
    reader can name the exact problem. Same acceptance rules as that reader."""
    rows = len(body)
    if rows == 0:
        return None
    text = "\n".join(body).replace("\r", "")
    low = text.lower()
    if "nan" in low or "inf" in low or "\n\n" in text or not text.strip():
        return None
    if any(line.count(",") != width - 1 or not line[:line.find(",")].isdigit()
           for line in body):
        return None
    text = _EMPTY_FIELD.sub("nan", text)
    try:
        a = np.array(text.replace("\n", ",").split(","), dtype=float).reshape(rows, width)
    except ValueError:
        return None
    n = a[:, 0]
    if np.isnan(a[:, :8]).any() or not np.all(n == np.round(n)) or np.abs(n).max() > 2**53:
        return None
    if rows > 1 and (np.any(np.diff(n) <= 0) or np.any(np.diff(a[:, 1]) <= 0)):
        return None
    if np.any(np.abs(a[:, 2:8]) > POSE_ABS_MAX):
        return None
    skin = a[:, 8:ncore]
    miss = np.isnan(skin)
    none = miss.all(axis=1)
    if np.any(miss.any(axis=1) & ~none):
        return None
    ok = skin[~none]
    if ok.size and (ok.min() < COUNT_MIN or ok.max() > COUNT_MAX):
        return None
    return (n.astype(np.int64), a[:, 1].copy(), a[:, 2:8].copy(), skin.copy(),
            a[:, ncore:ncore + nextra].copy(), np.flatnonzero(none).tolist())


def _num(path, lineno: int, column: str, text: str) -> float | None:
    s = text.strip()
    if s == "":
        return None
    try:
        v = float(s)
    except ValueError:
        raise FileFormatError(path, f"not a number: {text!r}", line=lineno, column=column)
    if not math.isfinite(v):
        raise FileFormatError(path, f"not a finite number: {text!r}", line=lineno, column=column)
    return v


def line_ranges(nums: Sequence[int]) -> str:
    """[2,3,4,8] -> '2-4, 8'."""
    out: list[str] = []
    start = prev = None
    for x in nums:
        if start is None:
            start = prev = x
        elif x == prev + 1:
            prev = x
        else:
            out.append(f"{start}-{prev}" if prev != start else f"{start}")
            start = prev = x
    if start is not None:
        out.append(f"{start}-{prev}" if prev != start else f"{start}")
    return ", ".join(out)
