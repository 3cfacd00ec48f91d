"""Runs tgpo's exported ONNX policies with onnxruntime on given observations and prints, per
phase, the largest difference from the actions Rust computed, as JSON.

    python3 tests/python/onnx_check.py EXPORT_DIR CASES_JSON

CASES_JSON: {"take_off": {"obs": [[17 floats], ...], "action": [[12 floats], ...]}, ...}
(observations in physical units, as policy.json describes them).
"""

import json
import sys

import numpy as np
import onnxruntime as ort


def main(export_dir: str, cases_path: str) -> None:
    with open(cases_path) as f:
        cases = json.load(f)
    out = {}
    for phase, case in cases.items():
        sess = ort.InferenceSession(f"{export_dir}/{phase}.onnx", providers=["CPUExecutionProvider"])
        obs = np.asarray(case["obs"], dtype=np.float32)
        (action,) = sess.run(["action"], {"obs": obs})
        want = np.asarray(case["action"], dtype=np.float32)
        out[phase] = {
            "rows": int(obs.shape[0]),
            "shape": list(action.shape),
            "max_abs_diff": float(np.max(np.abs(action - want))),
        }
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
