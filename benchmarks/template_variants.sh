#!/usr/bin/env bash
# Open-loop outcomes of the shipped template (sessions/sample) under what-if changes, through the
# CLI: the demonstration taught a few mm further along x, and/or the thumb base moved along tool
# x. For each variant: 150 trials (N_PERT) with the paper's 5 mm perturbation and 100
# (N_UNPERT) unperturbed (`--perturb-mm 0`), with batch seeds SEED (default 3000) and USEED
# (default SEED), on fresh copies of sessions/sample; with K set, the copies' keypoints are first picked again with
# `teachtool keypoints --k K` (the suggested classes; the shipped template is K=7 with the same
# classes).
#
#   benchmarks/template_variants.sh "0 +1 +2 -1 0@44 -1@44"     # ~80 s per variant, 2 cores
#
# A variant is DEMO_DX_MM[,DEMO_DY_MM][@THUMB_X_MM[,THUMB_Z_MM]][%FLEX_DEG][^JITTER_DEG]. DEMO_DX_MM (and
# DEMO_DY_MM) are added to every wrist x (and y) of the recorded demonstration (demo.csv), so
# every keypoint of the template moves with it, as if the operator had taught the grasp that
# much further along x (towards the fingertips) and y; THUMB_X_MM[,THUMB_Z_MM] replaces the
# thumb base's tool x (and z; committed: 39.6, -29.6 mm) in a scratch git worktree of HEAD,
# leaving this checkout untouched; FLEX_DEG is added to every rest angle of the index and middle
# fingers (+: more flexed; committed 0, 65, 60 degrees) in such a worktree; JITTER_DEG replaces
# the posture variation's half width (HandParams.rest_jitter_rad, committed 1 degree; 2 before
# 2026-12-24); SCENE_SED
# (a sed script) is applied to every variant's scene.py, e.g.
# SCENE_SED='s/recess_ring_radius_m: float = 0.008/recess_ring_radius_m: float = 0.006/'. Why: the tuning
# replay (tune_twin.py) and the template do not respond alike, so a change meant for the shipped
# figures is measured on the template. Do not edit while it runs.
#
# BLIND=1 adds a third batch per variant: the N_PERT perturbed draws again (batch seed SEED),
# every trial shifted blind (`--predict MODEL --blind`, MODEL default models/sample.pt), and a
# column with its success and the ceiling of any gated recovery on those draws: the open loop's
# successes plus the draws that only the shift made succeed (`report --compare`, paired by
# draw), as a share and as a multiple of the open loop (issue 10 asks the gated group for 2x):
#
#   BLIND=1 SEED=3951 benchmarks/template_variants.sh "0 0@44"    # ~3 min per variant
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VARIANTS=${1:-"0 +1 +2"}
W=${WORKERS:-2}
NP=${N_PERT:-150}   # perturbed trials per variant
NU=${N_UNPERT:-100}  # unperturbed trials per variant
SEED=${SEED:-3000}
USEED=${USEED:-$SEED}  # batch seed of the unperturbed replays
K=${K:-}  # keypoints --k K on every copy before its trials (empty: the shipped template's 7)
SCENE_SED=${SCENE_SED:-}  # a sed script applied to scene.py in every variant's worktree
BLIND=${BLIND:-}  # 1: a blind-shift batch on the perturbed draws, and the gated ceiling
MODEL=$(realpath "${MODEL:-models/sample.pt}")
TMP=$(mktemp -d)
cleanup() {
  for wt in "$TMP"/wt_*; do [ -d "$wt" ] && git -C "$ROOT" worktree remove --force "$wt"; done
  rm -rf "$TMP"
}
trap cleanup EXIT
counts() {  # the outcome lines of `teachtool trials`, as "S1 n (p %), F1 ..."
  python - "$1" <<'PY'
import re, sys
rows = dict(re.findall(r"^\s+(S1|F1|F2|F3|F4)\s+(\d+)", open(sys.argv[1]).read(), re.M))
n = sum(int(v) for v in rows.values()) or 1
print(", ".join(f"{k} {100 * int(rows.get(k, 0)) / n:.1f} %" for k in ("S1", "F1", "F2", "F3", "F4")))
PY
}
ceiling() {  # blind S1 and the gated ceiling, from the open-loop and blind batches' outputs
  python - "$1" "$2" "$3" "$NP" <<'PY'
import re, sys
p, b, rep, n = open(sys.argv[1]).read(), open(sys.argv[2]).read(), open(sys.argv[3]).read(), int(sys.argv[4])
s1 = lambda t: int((re.search(r"^\s+S1\s+(\d+)", t, re.M) or [0, 0])[1])
m = re.search(r"alone succeeded in (\d+), \S+ alone in (\d+)", rep)
if not m:
    sys.exit(f"template_variants.sh: no paired-by-draw line in the report:\n{rep}")
o, only_b = s1(p), int(m[1])
ratio = f"{(o + only_b) / o:.2f}x" if o else "-"
print(f"S1 {100 * s1(b) / n:.1f} %; ceiling {o + only_b}/{n} = {100 * (o + only_b) / n:.1f} % ({ratio} the open loop)")
PY
}
if [ -n "$BLIND" ]; then
  echo "| variant (demo x[,y] shift mm @ thumb base x mm % finger flex deg) | perturbed r <= 5 mm, n $NP | unperturbed, n $NU | blind shift, the same $NP draws; gated ceiling |"
  echo "| --- | --- | --- | --- |"
else
  echo "| variant (demo x[,y] shift mm @ thumb base x mm % finger flex deg) | perturbed r <= 5 mm, n $NP | unperturbed, n $NU |"
  echo "| --- | --- | --- |"
fi
for v in $VARIANTS; do
  jit=""; rest=$v
  [ "${rest%^*}" != "$rest" ] && { jit=${rest#*^}; rest=${rest%^*}; }
  flex=""
  [ "${rest%\%*}" != "$rest" ] && { flex=${rest#*%}; rest=${rest%\%*}; }
  shift_mm=${rest%@*}
  thumb=""; [ "$rest" != "$shift_mm" ] && thumb=${rest#*@}
  src=$ROOT
  if [ -n "$thumb$flex$jit$SCENE_SED" ]; then
    src="$TMP/wt_$(echo "t${thumb}f${flex}j${jit}" | tr '+.,-' 'pdcm')"
    if [ ! -d "$src" ]; then
      git -C "$ROOT" worktree add --detach -q "$src" HEAD
      python - "$src/teachtool/rig/twin/scene.py" "$thumb" "$flex" "$jit" <<'PY'
import sys
p, thumb, flex, jit = sys.argv[1:5]
s = open(p).read()
if thumb:
    old = 'name="thumb", base_m=(0.0396, 0.0, -0.0296)'
    assert old in s, "the thumb base is not the committed one: update template_variants.sh"
    tx, _, tz = thumb.partition(",")
    tz = float(tz) / 1000 if tz else -0.0296
    s = s.replace(old, f'name="thumb", base_m=({float(tx) / 1000!r}, 0.0, {tz!r})')
if flex:
    old = "rest_rad=(0.0, 65 * DEG, 60 * DEG)"
    assert s.count(old) == 2, "the finger rest angles are not the committed ones: update me"
    f = float(flex)
    s = s.replace(old, f"rest_rad=({f!r} * DEG, {65 + f!r} * DEG, {60 + f!r} * DEG)")
if jit:
    old = "rest_jitter_rad: float = 1.0 * DEG"
    assert old in s, "the posture variation is not the committed one: update me"
    s = s.replace(old, f"rest_jitter_rad: float = {float(jit)!r} * DEG")
open(p, "w").write(s)
PY
      if [ -n "$SCENE_SED" ]; then
        cp "$src/teachtool/rig/twin/scene.py" "$TMP/scene.before"
        sed -i "$SCENE_SED" "$src/teachtool/rig/twin/scene.py"
        if cmp -s "$TMP/scene.before" "$src/teachtool/rig/twin/scene.py"; then
          echo "SCENE_SED changed nothing in scene.py: $SCENE_SED" >&2; exit 2
        fi
      fi
    fi
  fi
  kinds="p u"; [ -n "$BLIND" ] && kinds="p u b"
  for kind in $kinds; do
    name="${kind}_$(echo "$v" | tr '+.@,%^-' 'pdacfjm')"
    cp -r sessions/sample "$TMP/$name"
    rm -rf "$TMP/$name/trials" "$TMP/$name/batches" "$TMP/$name/.lock"
    python - "$TMP/$name/demo.csv" "$shift_mm" <<'PY'
import sys
p = sys.argv[1]
d = [float(v) / 1000 for v in sys.argv[2].split(",")] + [0.0]
lines = open(p).read().splitlines(keepends=True)
head = lines[0].rstrip("\n").split(",")
ix, iy = head.index("x"), head.index("y")
out = [lines[0]]
for ln in lines[1:]:
    f = ln.rstrip("\n").split(",")
    if len(f) > iy and not ln.startswith("#"):
        f[ix] = repr(float(f[ix]) + d[0])
        f[iy] = repr(float(f[iy]) + d[1])
        ln = ",".join(f) + "\n"
    out.append(ln)
open(p, "w").write("".join(out))
PY
    if [ -n "$K" ]; then
      (cd "$TMP" && PYTHONPATH="$src" python -m teachtool --sessions-dir "$TMP" keypoints "$name" \
        --k "$K" --json) > /dev/null
    fi
    args=(--n "$NP" --seed "$SEED"); [ $kind = u ] && args=(--n "$NU" --seed "$USEED" --perturb-mm 0)
    [ $kind = b ] && args=(--n "$NP" --seed "$SEED" --predict "$MODEL" --blind)
    # Run from outside the checkout so that PYTHONPATH, not the current directory, says which
    # teachtool is imported (python -m puts the current directory first).
    (cd "$TMP" && PYTHONPATH="$src" python -m teachtool --sessions-dir "$TMP" trials "$name" \
      --workers "$W" "${args[@]}") > "$TMP/$name.txt" 2>&1
  done
  tag=$(echo "$v" | tr '+.@,%^-' 'pdacfjm')
  if [ -n "$BLIND" ]; then
    (cd "$TMP" && PYTHONPATH="$src" python -m teachtool --sessions-dir "$TMP" report "b_$tag" \
      --compare "p_$tag") > "$TMP/r_$tag.txt" 2>&1
    echo "| $v | $(counts "$TMP/p_$tag.txt") | $(counts "$TMP/u_$tag.txt") | $(ceiling "$TMP/p_$tag.txt" "$TMP/b_$tag.txt" "$TMP/r_$tag.txt") |"
  else
    echo "| $v | $(counts "$TMP/p_$tag.txt") | $(counts "$TMP/u_$tag.txt") |"
  fi
done
