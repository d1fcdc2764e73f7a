"""PyTorch twins of dme's benchmark networks (src/bench_shapes.rs), timed on the CPU.

    python3 benches/peers/torch_set_networks.py          # 2 threads (THREADS=1 for one)

Prints one line per case, `name milliseconds` (median of 20 timed calls after 5 warm-up calls),
with the names of the criterion benches in benches/dme_network.rs so that
benches/peers/compare_torch.py can pair them.
"""
import os
import statistics
import time

import torch
from torch import nn

torch.set_num_threads(int(os.environ.get("THREADS", "2")))
torch.manual_seed(0)


class Embedding(nn.Module):
    """phi (dense layers) on every element of a padded [batch, n, dim] set, then a pooling."""

    def __init__(self, dim, widths, pooling, activation):
        super().__init__()
        layers = []
        for width in widths:
            layers += [nn.Linear(dim, width), activation()]
            dim = width
        self.phi = nn.Sequential(*layers)
        self.pooling = pooling
        self.beta = nn.Parameter(10 * torch.rand(dim)) if pooling == "softmax" else None

    def forward(self, x):
        h = self.phi(x)
        if self.pooling == "mean":
            return h.mean(dim=1)
        if self.pooling == "max":
            return h.amax(dim=1)
        weights = torch.softmax(self.beta * h, dim=1)  # per feature, over the elements
        return (weights * h).sum(dim=1)


def leaky():
    return nn.LeakyReLU(0.2)


class Toy(nn.Module):
    """Case (a): 2048 sets of 10 elements of 6 values, phi 64-64 relu, head 64 relu - 1."""

    def __init__(self, pooling):
        super().__init__()
        self.embedding = Embedding(6, [64, 64], pooling, nn.ReLU)
        self.head = nn.Sequential(nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 1))

    def forward(self, x):
        return self.head(self.embedding(x))


class Swarm(nn.Module):
    """Case (b): the policy shape of the swarm experiments: 9 agents x 5, 4 objects x 6,
    4 proprioceptive values; phi 64 (relu for max pooling, else leaky relu 0.2), proprio 64,
    head 64 - 4."""

    def __init__(self, agents, objects):
        super().__init__()
        act = lambda pooling: nn.ReLU if pooling == "max" else leaky
        self.agents = Embedding(5, [64], agents, act(agents))
        self.objects = Embedding(6, [64], objects, act(objects))
        self.proprio = nn.Sequential(nn.Linear(4, 64), leaky())
        self.head = nn.Sequential(nn.Linear(192, 64), leaky(), nn.Linear(64, 4))

    def forward(self, a, o, p):
        return self.head(torch.cat([self.agents(a), self.objects(o), self.proprio(p)], dim=-1))


class PointCloud(nn.Module):
    """Case (c): the point-cloud classifier: 32 clouds x 1024 points x 3, phi 64-128 relu,
    head 64 relu - 8 classes."""

    def __init__(self, pooling):
        super().__init__()
        self.embedding = Embedding(3, [64, 128], pooling, nn.ReLU)
        self.head = nn.Sequential(nn.Linear(128, 64), nn.ReLU(), nn.Linear(64, 8))

    def forward(self, x):
        return self.head(self.embedding(x))


def train_step(model, x, labels):
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def call():
        opt.zero_grad()
        nn.functional.cross_entropy(model(x), labels).backward()
        opt.step()
    return call


def median_ms(call, runs=20, warm=5):
    for _ in range(warm):
        call()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def forward_backward(model, *inputs):
    def call():
        model.zero_grad()
        model(*inputs).sum().backward()
    return call


def forward(model, *inputs):
    def call():
        with torch.no_grad():
            model(*inputs)
    return call


for pooling in ["mean", "max", "softmax"]:
    model, x = Toy(pooling), torch.randn(2048, 10, 6)
    print(f"toy_{pooling}_fwd_bwd_2048x10x6 {median_ms(forward_backward(model, x)):.3f}")
    print(f"toy_{pooling}_fwd_2048x10x6 {median_ms(forward(model, x)):.3f}")

for agents, objects in [("mean", "max"), ("softmax", "softmax")]:
    model = Swarm(agents, objects)
    for batch in [10, 4096]:
        inputs = (torch.randn(batch, 9, 5), torch.randn(batch, 4, 6), torch.randn(batch, 4))
        print(f"swarm_{agents}_{objects}_fwd_B{batch} {median_ms(forward(model, *inputs), runs=50):.3f}")
        print(f"swarm_{agents}_{objects}_fwd_bwd_B{batch} {median_ms(forward_backward(model, *inputs)):.3f}")

for pooling in ["max", "softmax"]:
    model, x, labels = PointCloud(pooling), torch.randn(32, 1024, 3), torch.arange(32) % 8
    print(f"pointcloud_{pooling}_train_step_32x1024 {median_ms(train_step(model, x, labels)):.3f}")
