#!/usr/bin/env bash
# Remake the shipped sample session (sessions/sample) and model (models/sample.pt + .toml), and
# run the paper's experiments on the twin, printing the figures BENCHMARKS.md quotes.
#
# Seeds: demonstration 1; training trials seeds 100-107 (TRAIN_SEEDS; 650 trials each, 5200 in
# all: the paper trained on 650 real trials; on the twin 5200 gave +0.045 accuracy at 8 s over
# 1300 on three validation seeds and two training seeds, BENCHMARKS.md "5200 training trials,
# and the decision rule they need"; TRAIN_SEEDS="100 101" is the 1300-trial model shipped until
# 2026-12-25); fresh evaluation trials seed 400 (200 trials, never used in training or in
# choosing anything; seed 200 was used once to compare training lengths, see BENCHMARKS.md);
# alternating experiment seed 300: 375 trials in turn baseline / intervention / blind control
# (125 each: the paper's 250 plus the control), under the default decision rule (threshold,
# `teachtool trials --decision-rule`). Takes about 35 min on a 2-core machine from nothing
# (each batch of 650 training trials 2.5-3.5 min, training 3 min 19 s and 1.0 GB peak on
# 2026-12-25); 10-11 min with the training sessions there (REUSE_TRAIN=1 keeps training
# sessions that exist). Run from the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-benchmarks/out}
mkdir -p "$OUT"
W=${WORKERS:-2}
N_TRAIN=${N_TRAIN:-650}
TRAIN_SEEDS=${TRAIN_SEEDS:-"100 101 102 103 104 105 106 107"}
# checked before anything runs: each seed's session name takes one of these suffixes
suffixes=("" b c d e f g h i j)
read -r -a _seeds <<< "$TRAIN_SEEDS"
if [ "${#_seeds[@]}" -gt "${#suffixes[@]}" ]; then
  echo "make_shipped.sh: TRAIN_SEEDS takes at most ${#suffixes[@]} seeds (got ${#_seeds[@]})" >&2
  exit 2
fi
N_EVAL=${N_EVAL:-200}
N_ALT=${N_ALT:-375}
EPOCHS_ARG=${EPOCHS:+--epochs $EPOCHS}
SD=${SESSIONS:-sessions}
MD=${MODELS:-models}
log() { echo "[$(date -u +%H:%M:%S)] $*" >&2; }

if [ ! -d "$SD/sample" ]; then
  log "recording the scripted demonstration (seed 1)"
  teachtool --sessions-dir "$SD" record --rig twin --demo scripted --session sample --seed 1 --json > "$OUT/record.json"
  teachtool --sessions-dir "$SD" keypoints sample --k 7 --json > "$OUT/keypoints.json"
  # The operator's authoring step: tag the end of the lift and of the carry as what the motion
  # is. On today's twin the suggestions already say lift and carry (the demonstration's grasp
  # holds); on a twin where the sphere slips out at the lift they said "release" and
  # "approach", from the skin. (Replay ramps a recovery shift out before the push into the
  # dowel, the segment that ends at the "release" keypoint.)
  teachtool --sessions-dir "$SD" tag sample 4 lift > /dev/null
  teachtool --sessions-dir "$SD" tag sample 5 carry > /dev/null
fi

# Training batches: seed 100 is train650, 101 train650b, 102 train650c, ... (the names of the
# first two are those of every earlier section of BENCHMARKS.md).
TRAIN_SESSIONS=()
k=0
for S in $TRAIN_SEEDS; do
  name="train650${suffixes[$k]}"
  k=$((k + 1))
  TRAIN_SESSIONS+=("$name")
  if [ -z "${REUSE_TRAIN:-}" ] || [ ! -d "$SD/$name/trials" ]; then
    log "$N_TRAIN training trials (seed $S) into $name"
    rm -rf "${SD:?}/$name"
    teachtool --sessions-dir "$SD" record --rig twin --demo scripted --session "$name" --seed 1 --json > /dev/null
    cp "$SD/sample/template.toml" "$SD/$name/template.toml"
    /usr/bin/time -v teachtool --sessions-dir "$SD" trials "$name" --n "$N_TRAIN" --seed "$S" --workers "$W" --json > "$OUT/trials_$name.json" 2> "$OUT/trials_$name.time"
  fi
done

log "training (seed 0) on the ${#TRAIN_SESSIONS[@]} training sessions"
# shellcheck disable=SC2086
/usr/bin/time -v teachtool --sessions-dir "$SD" --models-dir "$MD" train "${TRAIN_SESSIONS[@]}" --out "$MD/sample.pt" --seed 0 --force $EPOCHS_ARG --json > "$OUT/train.json" 2> "$OUT/train.time"

log "$N_EVAL fresh evaluation trials (seed 400)"
rm -rf "$SD/eval200"
teachtool --sessions-dir "$SD" record --rig twin --demo scripted --session eval200 --seed 1 --json > /dev/null
cp "$SD/sample/template.toml" "$SD/eval200/template.toml"
teachtool --sessions-dir "$SD" trials eval200 --n "$N_EVAL" --seed 400 --workers "$W" --json > "$OUT/trials200.json"
teachtool --sessions-dir "$SD" --models-dir "$MD" eval "$MD/sample.pt" eval200 --json > "$OUT/eval200.json"

log "$N_ALT-trial alternating experiment with a blind control group (seed 300)"
rm -rf "$SD/alt250"
teachtool --sessions-dir "$SD" record --rig twin --demo scripted --session alt250 --seed 1 --json > /dev/null
cp "$SD/sample/template.toml" "$SD/alt250/template.toml"
teachtool --sessions-dir "$SD" --models-dir "$MD" trials alt250 --n "$N_ALT" --seed 300 --workers "$W" --predict "$MD/sample.pt" --alternate-blind --json > "$OUT/alt250.json"
teachtool --sessions-dir "$SD" report alt250 --json > "$OUT/report_alt250.json"
teachtool --sessions-dir "$SD" report alt250 | tee "$OUT/report_alt250.txt"
python benchmarks/info_probe.py "$SD/train650" | tee "$OUT/info_probe.txt"

# The same figures on a second pair of fresh seeds (evaluation 401, experiment 301), and the
# unperturbed replays (seed 500): BENCHMARKS.md quotes both seeds of every target.
for N in 401; do
  log "$N_EVAL fresh evaluation trials (seed $N)"
  rm -rf "$SD/eval$N"
  teachtool --sessions-dir "$SD" record --rig twin --demo scripted --session "eval$N" --seed 1 --json > /dev/null
  cp "$SD/sample/template.toml" "$SD/eval$N/template.toml"
  teachtool --sessions-dir "$SD" trials "eval$N" --n "$N_EVAL" --seed "$N" --workers "$W" --json > "$OUT/trials$N.json"
  teachtool --sessions-dir "$SD" --models-dir "$MD" eval "$MD/sample.pt" "eval$N" --json > "$OUT/eval$N.json"
done
for N in 301; do
  log "$N_ALT-trial alternating experiment with a blind control group (seed $N)"
  rm -rf "$SD/alt$N"
  teachtool --sessions-dir "$SD" record --rig twin --demo scripted --session "alt$N" --seed 1 --json > /dev/null
  cp "$SD/sample/template.toml" "$SD/alt$N/template.toml"
  teachtool --sessions-dir "$SD" --models-dir "$MD" trials "alt$N" --n "$N_ALT" --seed "$N" --workers "$W" --predict "$MD/sample.pt" --alternate-blind --json > "$OUT/alt$N.json"
  teachtool --sessions-dir "$SD" report "alt$N" > "$OUT/report_alt$N.txt"
done
log "100 unperturbed trials (seed 500)"
rm -rf "$SD/unpert"
teachtool --sessions-dir "$SD" record --rig twin --demo scripted --session unpert --seed 1 --json > /dev/null
cp "$SD/sample/template.toml" "$SD/unpert/template.toml"
teachtool --sessions-dir "$SD" trials unpert --n 100 --seed 500 --perturb-mm 0 --workers "$W" --json > "$OUT/unpert.json"
log "done; outputs in $OUT"
