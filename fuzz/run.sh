#!/usr/bin/env bash
# Runs every fuzz target for SECONDS (default 120) with libFuzzer (cargo-fuzz, nightly), one
# after the other, and prints one JSON line per target: executions, wall time, corpus size,
# crashes. New interesting inputs go to fuzz/corpus/TARGET/ (commit the small ones); a crash's
# input goes to fuzz/artifacts/TARGET/ (fix it, then keep it as fuzz/corpus/TARGET/crash-*).
#
#   cargo install cargo-fuzz && fuzz/run.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-120}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(wire shm_record policy_blob replay_checkpoint agent_checkpoint config)
cargo +nightly fuzz build -O "${targets[@]}" >/dev/null 2>&1 || cargo +nightly fuzz build -O
for t in "${targets[@]}"; do
  log=$(mktemp)
  start=$(date +%s.%N)
  set +e
  cargo +nightly fuzz run -O "$t" -- -max_total_time="$secs" -print_final_stats=1 -rss_limit_mb=4096 \
    -max_len=65536 >"$log" 2>&1
  rc=$?
  set -e
  end=$(date +%s.%N)
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  crashes=$(ls "artifacts/$t" 2>/dev/null | wc -l)
  corpus=$(ls "corpus/$t" | wc -l)
  printf '{"target":"%s","executions":%s,"seconds":%.0f,"corpus":%s,"artifacts":%s,"exit":%s}\n' \
    "$t" "${execs:-0}" "$(echo "$end - $start" | bc)" "$corpus" "$crashes" "$rc"
  if [ "$rc" -ne 0 ]; then grep -m5 -E 'panicked|ERROR|SUMMARY' "$log" >&2 || true; fi
  rm -f "$log"
done
