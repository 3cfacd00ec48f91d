#!/usr/bin/env bash
# Our learner's update speed as a ratio against a PyTorch (CPU) baseline of the same work,
# measured in the same run: `learner bench` and bench/torch_learner_baseline.py alternately,
# 5 times each, S seconds a run.
# Usage: bench/learner_vs_torch.sh [default] [S]   (no argument: the paper's 3 × 512, batch 1024;
#        `default`: the built-in default, 2 × 128, batch 128, LayerNorm critics, ICM 2 × 128;
#        S seconds, default 10, or env S). One JSON line.
set -euo pipefail
cd "$(dirname "$0")/.."
CFG=paper
if [[ "${1:-}" == default || "${1:-}" == paper ]]; then CFG="$1"; shift; fi
S="${1:-${S:-10}}"
LEARNER=target/release/learner
if [[ ! -x "$LEARNER" ]]; then
    echo "error: $LEARNER not found; build with \`cargo build --release\`" >&2
    exit 1
fi
python3 -c "import torch" 2>/dev/null || { echo "error: PyTorch missing; pip install torch" >&2; exit 1; }

if [[ "$CFG" == paper ]]; then
    ours=("$LEARNER" bench --paper)
    theirs=(python3 bench/torch_learner_baseline.py --hidden 512 512 512 --batch 1024 --icm-scale 1.0)
else  # learner's built-in default config (its ICM reward_scale is 0.01)
    ours=("$LEARNER" bench)
    theirs=(python3 bench/torch_learner_baseline.py --hidden 128 128 --batch 128 --icm-hidden 128 128 --icm-scale 0.01 --critic-layer-norm)
fi
# Same thread count on both sides: the baseline takes the learner's (candle's) count.
threads="$("${ours[@]}" --seconds 0 --warmup 0 | python3 -c 'import json,sys; print(json.load(sys.stdin)["threads"])')"
ours+=(--seconds "$S"); theirs+=(--threads "$threads" --seconds "$S")

# Load before we start (another build or bench skews the ratio, PyTorch's OpenMP the most).
load0="$(cut -d' ' -f1-3 /proc/loadavg)"
candle=() torch=()
for _ in 1 2 3 4 5; do
    candle+=("$("${ours[@]}")")
    torch+=("$("${theirs[@]}")")
done

# Each array element is one JSON line; medians and ratio in python3.
python3 - "$CFG" "$S" "$load0" "${candle[@]}" "${torch[@]}" <<'PY'
import json, statistics, sys
cfg, s, load, runs = sys.argv[1], float(sys.argv[2]), sys.argv[3], [json.loads(a) for a in sys.argv[4:]]
c = statistics.median(r["updates_per_s"] for r in runs[:5])
t = statistics.median(r["updates_per_s"] for r in runs[5:])
print(json.dumps({"config": cfg, "hidden": runs[0]["hidden"], "batch_size": runs[0]["batch_size"],
                  "threads": runs[0]["threads"], "seconds_per_run": s, "runs_each": 5,
                  "candle_updates_per_s": c, "pytorch_updates_per_s": t,
                  "candle_runs": [r["updates_per_s"] for r in runs[:5]],
                  "pytorch_runs": [r["updates_per_s"] for r in runs[5:]],
                  "pytorch_version": runs[5]["version"],
                  "candle_peak_rss_bytes": runs[0]["peak_rss_bytes"],
                  "pytorch_peak_rss_bytes": runs[5]["peak_rss_bytes"],
                  "loadavg_at_start": load, "ratio_candle_over_pytorch": c / t}))
PY
