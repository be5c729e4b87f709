"""Load a locowm-nn Mlp file into torch.nn.Sequential and compare a forward pass.

argv: <model.safetensors> <io.safetensors with tensors x and y>. Exits non-zero on mismatch.
"""
import json
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file

model_path, io_path = sys.argv[1], sys.argv[2]
with safe_open(model_path, "pt") as f:
    meta = f.metadata()
sizes = json.loads(meta["architecture"])
assert meta["activation"] == "elu", meta
layers = []
for i in range(len(sizes) - 1):
    layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
    if i < len(sizes) - 2:
        layers.append(torch.nn.ELU())
net = torch.nn.Sequential(*layers)
net.load_state_dict(load_file(model_path))  # strict: every name and shape must match
io = load_file(io_path)
with torch.no_grad():
    y = net(io["x"])
err = (y - io["y"]).abs().max().item()
print(f"max abs difference torch vs locowm: {err:.3e}")
sys.exit(0 if err <= 1e-5 else 1)
