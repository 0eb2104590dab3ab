#!/usr/bin/env bash
# Training variants of the predictor, compared on a validation batch that neither training nor
# the quoted evaluations use: accuracy by data length (trajectory time) on VAL_N fresh trials of
# the shipped template (batch seed VAL_SEED), for each variant trained on TRAIN (one or more
# space-separated sessions; default the shipped training set, sessions/train650 and
# sessions/train650b ... train650h, which benchmarks/make_shipped.sh makes).
#
#   VARIANTS="|--epochs 1|--epochs 2|--seed 1|--mode-head" benchmarks/train_variants.sh
#   TRAIN=sessions/train650 VARIANTS="|--seed 1" benchmarks/train_variants.sh   # 650 trials only
#
# VARIANTS: '|'-separated extra `teachtool train` arguments ('' = the shipped recipe, 4 epochs,
# seed 0). Training takes about 10 s per epoch per 1300 trials (3 min 6 s for the shipped 4
# epochs on 5200), plus ~1 min for the validation batch on 2 cores. Models go to a temporary
# folder (KEEP=DIR keeps them there, m1.pt, m2.pt, ... in the order of VARIANTS, with the
# validation session DIR/val); nothing shipped is touched. Do not edit while it runs.
#
# Besides accuracy, each row gives how the lab's decision rule would act on the validation
# trials at the first sample it may (7.0 s, no recovery acting: benchmarks/decision_rules.py):
# failure decisions at 7.0 s on failures / on successes, and all failure decisions by 9.0 s
# (RecoveryConfig.latest_decision_s). A model that is more accurate at 8 s but less sure at
# 7.0 s decides later, and a later shift rescues fewer (BENCHMARKS.md, "The twin since
# 2026-12-24 (evening)", the 2600-trial model).
set -euo pipefail
cd "$(dirname "$0")/.."
TRAIN=${TRAIN:-"sessions/train650 sessions/train650b sessions/train650c sessions/train650d sessions/train650e sessions/train650f sessions/train650g sessions/train650h"}
read -r -a TRAINS <<< "$TRAIN"
VAL_SEED=${VAL_SEED:-600}
VAL_N=${VAL_N:-200}
VARIANTS=${VARIANTS:-"|--epochs 2"}
W=${WORKERS:-2}
if [ -n "${KEEP:-}" ]; then
  [ -e "$KEEP" ] && { echo "KEEP=$KEEP exists: choose a new folder" >&2; exit 2; }
  mkdir -p "$KEEP"
  TMP=$(cd "$KEEP" && pwd)
else
  TMP=$(mktemp -d)
  trap 'rm -rf "$TMP"' EXIT
fi
for t in "${TRAINS[@]}"; do
  [ -d "$t/trials" ] || { echo "no trials in $t: run benchmarks/make_shipped.sh first" >&2; exit 2; }
done
# shellcheck source=benchmarks/fresh_copies.sh
. benchmarks/fresh_copies.sh
SD=$TMP fresh_copy val
echo "[$(date -u +%H:%M:%S)] validation batch: $VAL_N trials, seed $VAL_SEED" >&2
teachtool --sessions-dir "$TMP" trials val --n "$VAL_N" --seed "$VAL_SEED" --workers "$W" > /dev/null
echo "| variant (teachtool train ...) | accuracy at 5 / 6 / 7 / 8 / 9 / 10 / 15 s | lab rule: failure decisions at 7.0 s on failures / successes; by 9.0 s | held-out loss by epoch |"
echo "| --- | --- | --- | --- |"
IFS='|' read -r -a vs <<< "$VARIANTS"
i=0
for v in "${vs[@]}"; do
  i=$((i + 1))
  # shellcheck disable=SC2086
  teachtool --models-dir "$TMP" train "${TRAINS[@]}" --out "$TMP/m$i.pt" --force $v --json > "$TMP/train$i.json"
  teachtool --models-dir "$TMP" --sessions-dir "$TMP" eval "$TMP/m$i.pt" val --json > "$TMP/eval$i.json"
  python - "$TMP/eval$i.json" "$TMP/m$i.toml" "${v:-(shipped recipe)}" "$TMP/m$i.pt" "$TMP/val" <<'PY'
import json, sys, tomllib
sys.path.insert(0, "benchmarks")
from decision_rules import first_decisions
from teachtool.predict.dataset import as_sequences
from teachtool.predict.decision import DecisionConfig
from teachtool.predict.io import load_model
from teachtool.session import Session
pred = load_model(sys.argv[4])
seqs, _ = as_sequences(list(Session.open(sys.argv[5]).trials()), pred.config.n_skin_channels)
first = first_decisions(pred, seqs, DecisionConfig(rule="lab"))
rate = pred.config.rate_hz
def count(at_s, failures):
    return sum(1 for q, d in zip(seqs, first) if d is not None and d.failure
               and d.index / rate <= at_s + 1e-9 and q.failure == failures)
gate = (f"{count(7.0, True)} / {count(7.0, False)}; "
        f"{count(9.0, True)} / {count(9.0, False)} (of {sum(q.failure for q in seqs)} failures)")
e = json.load(open(sys.argv[1]))
acc = dict(zip(e["lengths_s"], e["accuracy"]))
card = tomllib.load(open(sys.argv[2], "rb"))
ho = card["training"].get("held_out_loss_curve", [])
cells = " / ".join(f"{acc[s]:.3f}" if s in acc else "-" for s in (5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 15.0))
print(f"| {sys.argv[3]} | {cells} | {gate} | {', '.join(f'{x:.3f}' for x in ho)} |")
PY
done
