"""PyTorch peer of the deploy tick's networks (cargo xtask bench deploy --torch PYTHON).

Reads the directory xtask wrote: actor, world model (with its input normaliser, if any) and
adapter as safetensors, the recorded observations and our actions for them; builds the same
three networks with torch.nn, checks on the first rows that it computes our actions, then
times one control step (base policy, world model on [o, a_b], adapter on [o, a_b, z]) per
observation, batch 1, eager mode under torch.inference_mode on 1 thread. Prints one JSON line.
"""
import json
import sys
import time

import torch
from safetensors import safe_open


def load(path):
    with safe_open(path, framework="pt") as f:
        meta = f.metadata()
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    sizes = json.loads(meta["architecture"])
    layers = []
    for layer in range(len(sizes) - 1):
        lin = torch.nn.Linear(sizes[layer], sizes[layer + 1])
        lin.weight.data.copy_(tensors[f"{2 * layer}.weight"])
        lin.bias.data.copy_(tensors[f"{2 * layer}.bias"])
        layers.append(lin)
        if layer < len(sizes) - 2:
            layers.append(torch.nn.ELU())
    return torch.nn.Sequential(*layers).eval(), tensors, meta


def main():
    d = sys.argv[1]
    torch.set_num_threads(1)
    actor, _, _ = load(f"{d}/actor.safetensors")
    wm, wt, wmeta = load(f"{d}/world_model.safetensors")
    adapter, _, _ = load(f"{d}/adapter.safetensors")
    if "input_norm.mean" in wt:
        mean, var = wt["input_norm.mean"], wt["input_norm.var"]
        std = torch.sqrt(var) + float(wmeta["input_norm.eps"])
    else:
        mean, std = None, None
    with safe_open(f"{d}/obs.safetensors", framework="pt") as f:
        obs = f.get_tensor("obs")
        ours = f.get_tensor("actions")

    def step(o):
        a_b = actor(o)
        x = torch.cat([o, a_b], dim=-1)
        if mean is not None:
            x = (x - mean) / std
        z = wm(x)
        return a_b + adapter(torch.cat([o, a_b, z], dim=-1))

    with torch.inference_mode():
        rows = [obs[i : i + 1] for i in range(obs.shape[0])]
        n = ours.shape[0]
        check = torch.cat([step(r) for r in rows[:n]])
        max_diff = (check - ours).abs().max().item()
        for r in rows[:20]:
            step(r)
        times = []
        for r in rows:
            t0 = time.perf_counter()
            step(r)
            times.append((time.perf_counter() - t0) * 1e6)
    times.sort()
    at = lambda q: times[round((len(times) - 1) * q)]
    print(json.dumps({
        "torch_version": torch.__version__,
        "threads": torch.get_num_threads(),
        "p50_us": at(0.5),
        "p99_us": at(0.99),
        "max_us": times[-1],
        "max_abs_diff_vs_ours": max_diff,
    }))


if __name__ == "__main__":
    main()
