# Sourced (not run) by the benchmark scripts that replay the shipped template on fresh copies of
# sessions/sample: fresh_accuracy.sh, paper_experiment.sh and train_variants.sh (its validation
# batch). Run from the repository root.

# sessions_dir: SD becomes $KEEP_SESSIONS (created if missing), where the sessions are kept for
# later `teachtool report` or paired_groups.py, or else a temporary folder removed on exit.
sessions_dir() {
  if [ -n "${KEEP_SESSIONS:-}" ]; then
    SD=$KEEP_SESSIONS; mkdir -p "$SD"
  else
    SD=$(mktemp -d)
    trap 'rm -rf "$SD"' EXIT
  fi
}

# fresh_copy NAME: $SD/NAME becomes a copy of sessions/sample without its trials, batches or
# lock, so a batch there starts from trial 0 with the shipped demonstration and template.
fresh_copy() {
  rm -rf "${SD:?}/$1"
  cp -r sessions/sample "$SD/$1"
  rm -rf "$SD/$1/trials" "$SD/$1/batches" "$SD/$1/.lock"
}
