#!/usr/bin/env bash
# The predictor's accuracy on fresh trials, the way issue 10's "done when" asks for it: for each
# seed, a fresh copy of sessions/sample (its trials removed), `teachtool trials --n 200 --seed N`
# with the 5 mm perturbation, then `teachtool eval MODEL` on it. Prints one line per seed with the
# open-loop outcome counts and the accuracy at 8 s and 15 s of trajectory time (80 and 150
# samples at 10 Hz), and leaves each `eval --json` in $OUT/fresh_eval_<seed>.json.
#
#   SEEDS="410 411" benchmarks/fresh_accuracy.sh     # ~35 s per seed on 2 cores
#
# N_EVAL: trials per seed (default 200); MODEL: the predictor (default models/sample.pt);
# PERTURB_MM: the perturbation radius (default the trials command's, 5 mm); KEEP_SESSIONS: a
# directory to keep the sessions in; by default they go in a temporary one, removed at the end.
# Use each seed once: trial k's draw depends only on the batch seed and k.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-benchmarks/out}
SEEDS=${SEEDS:?set SEEDS, e.g. SEEDS=\"410 411\"}
N=${N_EVAL:-200}
W=${WORKERS:-2}
MODEL=${MODEL:-models/sample.pt}
PERTURB_ARGS=()
if [ -n "${PERTURB_MM:-}" ]; then PERTURB_ARGS=(--perturb-mm "$PERTURB_MM"); fi
[ -f "$MODEL" ] || { echo "fresh_accuracy.sh: no model at $MODEL" >&2; exit 2; }
[ -d sessions/sample ] || { echo "fresh_accuracy.sh: no sessions/sample here" >&2; exit 2; }
mkdir -p "$OUT"
# shellcheck source=benchmarks/fresh_copies.sh
. benchmarks/fresh_copies.sh
sessions_dir
for S in $SEEDS; do
  name="fresh_eval_$S"
  fresh_copy "$name"
  echo "[$(date -u +%H:%M:%S)] seed $S: $N trials" >&2
  teachtool --sessions-dir "$SD" trials "$name" --n "$N" --seed "$S" --workers "$W" \
    ${PERTURB_ARGS[@]+"${PERTURB_ARGS[@]}"} --json > "$OUT/fresh_trials_$S.json"
  teachtool --sessions-dir "$SD" eval "$MODEL" "$name" --json > "$OUT/fresh_eval_$S.json"
  python - "$OUT/fresh_eval_$S.json" "$S" "$SD/$name" <<'PY'
import collections, json, pathlib, sys
import tomllib
r = json.load(open(sys.argv[1]))
acc = dict(zip(r["lengths_s"], r["accuracy"]))
codes = collections.Counter()
for meta in pathlib.Path(sys.argv[3], "trials").glob("*/trial.toml"):
    codes[tomllib.loads(meta.read_text()).get("label", "unlabelled")] += 1
n = sum(codes.values())
modes = ", ".join(f"{k} {v} ({100 * v / n:.1f} %)" for k, v in sorted(codes.items(), key=str))
print(f"seed {sys.argv[2]}: {r['n_trials']} trials evaluated; accuracy at 8 s "
      f"{acc.get(8.0, float('nan')):.3f}, at 15 s {acc.get(15.0, float('nan')):.3f}; "
      f"outcomes {modes}")
PY
done
