"""Rebuilds a dme SetNetwork's forward pass in PyTorch from its safetensors file and checks it
against the outputs dme computed (written by `cargo run --release --example export_safetensors`).

    pip install torch safetensors
    python3 docs/check_in_pytorch.py target/dme-export

Only the file format is shared with dme: the spec comes from the model file's metadata
(`dme.spec`, JSON), every tensor by its documented name.
"""
import json
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file


def activation(name):
    """dme activation strings: identity, relu, tanh, leaky_relu(s), elu(a)."""
    base, _, arg = name.partition("(")
    arg = float(arg.rstrip(")")) if arg else None
    return {
        "identity": lambda x: x,
        "relu": torch.relu,
        "tanh": torch.tanh,
        "leaky_relu": lambda x: torch.nn.functional.leaky_relu(x, 0.2 if arg is None else arg),
        "elu": lambda x: torch.nn.functional.elu(x, 1.0 if arg is None else arg),
    }[base]


def mlp(w, prefix, n_layers, x, acts):
    for i in range(n_layers):
        x = acts[i](x @ w[f"{prefix}.{i}.weight"].T + w[f"{prefix}.{i}.bias"])
    return x


def pool(kind, h, seg, n, beta=None):
    """Pools rows h [rows, d] of n sets; seg[r] = the set of row r. Empty sets give zeros."""
    d = h.shape[1]
    idx = seg[:, None].expand(-1, d)
    zeros = torch.zeros(n, d, dtype=h.dtype)
    count = torch.zeros(n, dtype=h.dtype).index_add_(0, seg, torch.ones_like(seg, dtype=h.dtype))
    if kind == "sum":
        return zeros.index_add(0, seg, h)
    if kind == "mean":
        return zeros.index_add(0, seg, h) / count.clamp(min=1)[:, None]
    if kind in ("max", "min"):
        return zeros.scatter_reduce(0, idx, h, "amax" if kind == "max" else "amin", include_self=False)
    # softmax with per-feature temperature beta (dme subtracts the max of beta*h per set)
    z = beta * h
    zmax = zeros.scatter_reduce(0, idx, z, "amax", include_self=False)
    e = torch.exp(z - zmax[seg])
    s = zeros.index_add(0, seg, e)
    return zeros.index_add(0, seg, e / s[seg] * h)


def forward(model_path, inputs):
    w = load_file(model_path)
    with safe_open(model_path, "pt") as f:
        spec = json.loads(f.metadata()["dme.spec"])
    parts = []
    for s in spec["sets"]:
        name, x = s["name"], inputs[f"{s['name']}.data"]
        offsets = inputs[f"{name}.offsets"]
        n = offsets.numel() - 1
        seg = torch.repeat_interleave(torch.arange(n), offsets[1:] - offsets[:-1])
        h = mlp(w, f"{name}.phi", len(s["phi"]), x, [activation(s["activation"])] * len(s["phi"]))
        pools = s["pooling"] if isinstance(s["pooling"], list) else [s["pooling"]]
        for kind in pools:
            parts.append(pool(kind, h, seg, n, w.get(f"{name}.beta")))
    if spec.get("flat"):
        f = spec["flat"]
        parts.append(mlp(w, "flat", len(f["widths"]), inputs["flat"], [activation(f["activation"])] * len(f["widths"])))
    x = torch.cat(parts, dim=1)
    if spec.get("head"):
        h = spec["head"]
        acts = [activation(h["activation"])] * len(h["widths"]) + [activation(h["output_activation"])]
        x = mlp(w, "head", len(acts), x, acts)
    return x


if __name__ == "__main__":
    d = sys.argv[1] if len(sys.argv) > 1 else "target/dme-export"
    ours = forward(f"{d}/model.safetensors", load_file(f"{d}/inputs.safetensors"))
    theirs = load_file(f"{d}/outputs.safetensors")["output"]
    err = ((ours - theirs).abs() / theirs.abs().clamp(min=1)).max().item()
    print(f"PyTorch rebuild vs dme: {ours.shape[0]} samples x {ours.shape[1]} outputs, max relative difference {err:.2e}")
    sys.exit(0 if err < 1e-5 else 1)
