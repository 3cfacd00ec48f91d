#!/usr/bin/env bash
# The training service's speed with 1, 2 and 4 local actors: env steps/s (summed over actors),
# learner updates/s and policy lag, read from `learner status` after a warm-up.
# Usage: bench/service_actors.sh [CONFIG] [SECONDS]   (default: assets/configs/default.toml, 60)
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG=${1:-assets/configs/default.toml}
SECONDS_RUN=${2:-60}
cargo build --release --workspace --bins >/dev/null 2>&1   # the workspace, as everywhere: a -p build rebuilds dependencies
out=$(mktemp -d)
for n in 1 2 4; do
  sed "s|^shm_service = .*|shm_service = \"tgpo/bench/$$/$n\"|; s|^metrics_addr = .*|metrics_addr = \"\"|" "$CONFIG" > "$out/cfg.toml"
  ./target/release/learner --config "$out/cfg.toml" --local-actors "$n" --run-dir "$out/run$n" --addr 127.0.0.1:50199 >"$out/l$n.out" 2>"$out/l$n.err" &
  pid=$!
  sleep "$SECONDS_RUN"
  ./target/release/learner status --addr http://127.0.0.1:50199 --raw > "$out/s$n.txt" || true
  ./target/release/learner status --addr http://127.0.0.1:50199 | head -1
  kill -TERM $pid; wait $pid || true
  python3 - "$out/s$n.txt" "$n" <<'PY'
import re, sys
t = open(sys.argv[1]).read()
f = lambda k: float(re.search(k + r": ([0-9.e+-]+)", t).group(1))
print(f'{{"local_actors": {sys.argv[2]}, "env_steps_per_s": {f("env_steps_per_s"):.0f}, "updates_per_s": {f("updates_per_s"):.1f}, "mean_policy_lag_updates": {f("mean_policy_lag_updates"):.1f}}}')
PY
done
