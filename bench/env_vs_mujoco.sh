#!/usr/bin/env bash
# Our environment's speed as a ratio against MuJoCo, measured in the same run: `actor bench`,
# bench/mujoco_env_baseline.py (the PD law in Python at every physics step) and the same with
# MuJoCo's built-in position actuators (--builtin), alternately, 5 times each, S seconds a run.
# Usage: [ACTOR=BIN] bench/env_vs_mujoco.sh [S] [CONFIG]   (S default 4; CONFIG: `actor bench
# --config`, e.g. another solver setting; ACTOR: the actor binary, default target/release/actor).
# Prints one JSON line of medians.
set -euo pipefail
cd "$(dirname "$0")/.."
S="${1:-4}"
CONFIG=()
if [[ -n "${2:-}" ]]; then CONFIG=(--config "$2"); fi
ACTOR="${ACTOR:-target/release/actor}"
if [[ ! -x "$ACTOR" ]]; then
    echo "error: $ACTOR not found; build with \`cargo build --release\`" >&2
    exit 1
fi

rapier=() mujoco=() builtin=()
for _ in 1 2 3 4 5; do
    rapier+=("$("$ACTOR" bench --seconds "$S" "${CONFIG[@]}")")
    mujoco+=("$(python3 bench/mujoco_env_baseline.py --seconds "$S")")
    builtin+=("$(python3 bench/mujoco_env_baseline.py --builtin --seconds "$S")")
done

# Each array element is one JSON line; medians and ratio in python3.
python3 - "$S" "${rapier[@]}" "${mujoco[@]}" "${builtin[@]}" <<'EOF'
import json, statistics, sys
s, runs = float(sys.argv[1]), [json.loads(a) for a in sys.argv[2:]]
rapier = statistics.median(r["physics_steps_per_s"] for r in runs[:5])
mujoco = statistics.median(r["physics_steps_per_s"] for r in runs[5:10])
builtin = statistics.median(r["physics_steps_per_s"] for r in runs[10:])
print(json.dumps({"seconds_per_run": s, "runs_each": 5,
                  "rapier_solver_iterations": runs[0]["solver_iterations"],
                  "rapier_pgs_iterations": runs[0]["pgs_iterations"],
                  "rapier_physics_steps_per_s": rapier, "mujoco_physics_steps_per_s": mujoco,
                  "mujoco_builtin_physics_steps_per_s": builtin,
                  "mujoco_version": runs[5]["version"], "ratio_rapier_over_mujoco": rapier / mujoco,
                  "ratio_rapier_over_mujoco_builtin": rapier / builtin}))
EOF
