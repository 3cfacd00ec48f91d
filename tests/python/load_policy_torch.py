"""Example: a tgpo policy in PyTorch. Loads a weights file (policy.safetensors) into two
torch MLPs, runs the observations of one test jump exported by `actor export-onnx`, and
compares with the actions tgpo computed.

    actor export-onnx --checkpoint assets/policies/default.safetensors --out runs/onnx
    python3 tests/python/load_policy_torch.py assets/policies/default.safetensors runs/onnx

Needs torch and safetensors (pip install torch safetensors).
The weights file holds, per phase, `{take_off,flight_landing}/actor/l{i}/{weight,bias}`:
Linear layers with ReLU between them; the last one's output is [mu (12), raw log sigma (12)].
The mean action is tanh(mu) of the scaled observation (policy.json: observation.scale_in_graph).
"""

import json
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file


def load_policies(path: str) -> dict[str, torch.nn.Sequential]:
    with safe_open(path, framework="pt") as f:
        meta = f.metadata()
    assert meta.get("format") == "tgpo-policy-v1", f"{path}: format {meta.get('format')!r}"
    tensors = load_file(path)
    nets = {}
    for phase in ("take_off", "flight_landing"):
        layers = []
        i = 0
        while f"{phase}/actor/l{i}/weight" in tensors:
            w = tensors[f"{phase}/actor/l{i}/weight"]
            lin = torch.nn.Linear(w.shape[1], w.shape[0])
            with torch.no_grad():
                lin.weight.copy_(w)
                lin.bias.copy_(tensors[f"{phase}/actor/l{i}/bias"])
            layers += [lin, torch.nn.ReLU()]
            i += 1
        nets[phase] = torch.nn.Sequential(*layers[:-1])  # no ReLU after the last layer
    return nets


def mean_action(net: torch.nn.Sequential, obs: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    out = net(obs * scale)
    return torch.tanh(out[..., :12])


def main(weights: str, export_dir: str) -> None:
    nets = load_policies(weights)
    with open(f"{export_dir}/policy.json") as f:
        iface = json.load(f)
    with open(f"{export_dir}/jump.json") as f:
        jump = json.load(f)
    scale = torch.tensor(iface["observation"]["scale_in_graph"])
    worst = 0.0
    with torch.no_grad():
        for step in jump:
            a = mean_action(nets[step["phase"]], torch.tensor(step["obs"]), scale)
            worst = max(worst, float((a - torch.tensor(step["action"])).abs().max()))
    phases = [s["phase"] for s in jump]
    print(json.dumps({
        "steps": len(jump),
        "take_off_steps": phases.count("take_off"),
        "flight_landing_steps": phases.count("flight_landing"),
        "max_abs_diff": worst,
    }))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
