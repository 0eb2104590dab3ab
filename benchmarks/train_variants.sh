#!/usr/bin/env bash
# Training variants of the predictor, compared on a validation batch that neither training nor
# the quoted evaluations use: accuracy by data length (trajectory time) on VAL_N fresh trials of
# the shipped template (batch seed VAL_SEED), for each variant trained on TRAIN (one or more
# space-separated sessions; default the shipped training set, sessions/train650 and
# sessions/train650b, which benchmarks/make_shipped.sh makes).
#
#   VARIANTS="|--epochs 1|--epochs 2|--seed 1|--mode-head" benchmarks/train_variants.sh
#   TRAIN=sessions/train650 VARIANTS="|--seed 1" benchmarks/train_variants.sh   # 650 trials only
#
# VARIANTS: '|'-separated extra `teachtool train` arguments ('' = the shipped recipe, 4 epochs,
# seed 0). ~30 s per variant plus ~1 min for the validation batch on 2 cores. Models go to a
# temporary folder; nothing shipped is touched. Do not edit while it runs.
set -euo pipefail
cd "$(dirname "$0")/.."
TRAIN=${TRAIN:-"sessions/train650 sessions/train650b"}
read -r -a TRAINS <<< "$TRAIN"
VAL_SEED=${VAL_SEED:-600}
VAL_N=${VAL_N:-200}
VARIANTS=${VARIANTS:-"|--epochs 2"}
W=${WORKERS:-2}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
for t in "${TRAINS[@]}"; do
  [ -d "$t/trials" ] || { echo "no trials in $t: run benchmarks/make_shipped.sh first" >&2; exit 2; }
done
cp -r sessions/sample "$TMP/val"
rm -rf "$TMP/val/trials" "$TMP/val/batches" "$TMP/val/.lock"
echo "[$(date -u +%H:%M:%S)] validation batch: $VAL_N trials, seed $VAL_SEED" >&2
teachtool --sessions-dir "$TMP" trials val --n "$VAL_N" --seed "$VAL_SEED" --workers "$W" > /dev/null
echo "| variant (teachtool train ...) | accuracy at 5 / 6 / 7 / 8 / 9 / 10 / 15 s | held-out loss by epoch |"
echo "| --- | --- | --- |"
IFS='|' read -r -a vs <<< "$VARIANTS"
i=0
for v in "${vs[@]}"; do
  i=$((i + 1))
  # shellcheck disable=SC2086
  teachtool --models-dir "$TMP" train "${TRAINS[@]}" --out "$TMP/m$i.pt" --force $v --json > "$TMP/train$i.json"
  teachtool --models-dir "$TMP" --sessions-dir "$TMP" eval "$TMP/m$i.pt" val --json > "$TMP/eval$i.json"
  python - "$TMP/eval$i.json" "$TMP/m$i.toml" "${v:-(shipped recipe)}" <<'PY'
import json, sys, tomllib
e = json.load(open(sys.argv[1]))
acc = dict(zip(e["lengths_s"], e["accuracy"]))
card = tomllib.load(open(sys.argv[2], "rb"))
ho = card["training"].get("held_out_loss_curve", [])
cells = " / ".join(f"{acc[s]:.3f}" if s in acc else "-" for s in (5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 15.0))
print(f"| {sys.argv[3]} | {cells} | {', '.join(f'{x:.3f}' for x in ho)} |")
PY
done
