#!/usr/bin/env bash
# The paper's experiment, through the CLI with the skin on, on a *variant* of the twin (not the
# committed defaults): PATCH (default benchmarks/twin_variant_pad030.patch: index and middle pad
# friction 0.35 -> 0.30 and the scripted wrist path 2.5 mm further back, the variant found by the
# shift-spoil search in BENCHMARKS.md). Applies the patch in a temporary git worktree, records the
# demonstration (seed 1) and tags it as make_shipped.sh does, runs N_TRAIN training trials (seed
# 100), trains (seed 0), evaluates on N_EVAL fresh trials (seed 400) and runs the alternating
# experiment with the blind control group (N_ALT trials, seed 300). Prints the eval and report.
# Run from the repository root; about 10-15 minutes on 2 cores with the defaults below.
# BASE (default HEAD) is the commit the patch applies to: the patches made before the twin of
# 2026-12-18 was adopted (pad030, r1, r1_pad031, tip_end, r1c) apply to BASE=4e9ff00, the
# previous twin; their BENCHMARKS figures were measured there.
set -euo pipefail
cd "$(dirname "$0")/.."
PATCH=${PATCH:-benchmarks/twin_variant_pad030.patch}
BASE=${BASE:-HEAD}
N_TRAIN=${N_TRAIN:-400}
N_EVAL=${N_EVAL:-100}
N_ALT=${N_ALT:-225}
W=${WORKERS:-2}
WT=$(mktemp -d /tmp/twin_variant_XXXX)
OUT=${OUT:-$WT/out}
trap 'git worktree remove --force "$WT/src" >/dev/null 2>&1 || true' EXIT
git worktree add -q --detach "$WT/src" "$BASE"
git -C "$WT/src" apply "$(realpath "$PATCH")" || {
  echo "twin_variant_experiment: $PATCH does not apply to $BASE (patches made before 2026-12-18 need BASE=4e9ff00)" >&2; exit 1; }
mkdir -p "$OUT" "$WT/sessions" "$WT/models"
export PYTHONPATH="$WT/src"
# Run from the patched tree: with "python -m", the working directory comes first on sys.path, so
# from the repository root this would run the committed teachtool, not the patched one.
tt() { (cd "$WT/src" && python -m teachtool --sessions-dir "$WT/sessions" --models-dir "$WT/models" "$@"); }
got=$(cd "$WT/src" && python -c 'import teachtool, os; print(os.path.dirname(os.path.dirname(teachtool.__file__)))')
[ "$got" = "$WT/src" ] || { echo "twin_variant_experiment: teachtool imports from $got, not the patched $WT/src" >&2; exit 1; }
log() { echo "[$(date -u +%H:%M:%S)] $*" >&2; }
log "variant: $PATCH on $BASE; work in $WT"
for s in sample train eval alt; do tt record --rig twin --demo scripted --session $s --seed 1 --json > /dev/null; done
tt keypoints sample --k 7 --json > "$OUT/keypoints.json"
tt tag sample 4 lift > /dev/null
tt tag sample 5 carry > /dev/null
for s in train eval alt; do cp "$WT/sessions/sample/template.toml" "$WT/sessions/$s/template.toml"; done
log "$N_TRAIN training trials (seed 100)"
tt trials train --n "$N_TRAIN" --seed 100 --workers "$W" --json > "$OUT/train_trials.json"
log "training (seed 0)"
tt train train --out "$WT/models/variant.pt" --seed 0 --json > "$OUT/train.json"
log "$N_EVAL evaluation trials (seed 400)"
tt trials eval --n "$N_EVAL" --seed 400 --workers "$W" --json > "$OUT/eval_trials.json"
tt eval "$WT/models/variant.pt" eval | tee "$OUT/eval.txt"
log "$N_ALT-trial alternating experiment with the blind control (seed 300)"
tt trials alt --n "$N_ALT" --seed 300 --workers "$W" --predict "$WT/models/variant.pt" --alternate-blind --json > "$OUT/alt_trials.json"
tt report alt | tee "$OUT/report_alt.txt"
python -c "import json,sys; d=json.load(open('$OUT/train_trials.json')); print('training outcomes:', d.get('counts'))"
log "done; outputs in $OUT"
