#!/usr/bin/env python3
"""Behaviour cloning in PyTorch from a cavenav dataset, evaluated through VectorCaveEnv.

Collects expert demonstrations with cavenav.collect (unless --data is given), trains a small
camera + LiDAR network in PyTorch on cavenav.Dataset's arrays, then drives N environments at
once with it and prints the success rate. Needs torch (not a dependency of cavenav):
pip install torch.

Usage: python3 examples/python/torch_bc.py [--data DIR] [--epochs 3] [--envs 16]
"""

import argparse
import sys
import tempfile

import numpy as np

try:
    import torch
    from torch import nn
except ImportError:
    sys.exit("this example needs PyTorch, which cavenav does not install: pip install torch")

import cavenav


class Net(nn.Module):
    """Camera through two strided convolutions, LiDAR through a linear layer, fused."""

    def __init__(self):
        super().__init__()
        self.camera = nn.Sequential(
            nn.Conv2d(3, 16, 5, stride=2), nn.ReLU(), nn.Conv2d(16, 32, 5, stride=2), nn.ReLU(), nn.Flatten()
        )
        self.lidar = nn.Sequential(nn.Linear(20, 64), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(32 * 13 * 13 + 64, 128), nn.ReLU(), nn.Linear(128, 3))

    def forward(self, camera, lidar):
        """camera: (B, 64, 64, 3) uint8; lidar: (B, 20) in [0, 1] -> logits (B, 3)."""
        x = camera.permute(0, 3, 1, 2).float() / 255.0
        return self.head(torch.cat([self.camera(x), self.lidar(lidar)], 1))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="a cavenav dataset (default: collect 20 expert episodes)")
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--suite", default="random")
    args = parser.parse_args()
    data = args.data or tempfile.mkdtemp(prefix="cavenav-demos-")
    if not args.data:
        cavenav.collect(suites=[args.suite], episodes=20, seed=1, out=data)
    ds = cavenav.Dataset(data)
    arrays = ds.arrays("camera", "lidar", "action")
    max_range = ds.info["sensors"]["lidar"]["max_range"]
    camera = torch.from_numpy(arrays["camera"])
    lidar = torch.from_numpy(np.clip(arrays["lidar"] / max_range, 0, 1).astype(np.float32))
    target = torch.from_numpy(arrays["action"].astype(np.int64))
    print(f"{ds}: training on {len(target)} frames")
    net = Net()
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    for epoch in range(args.epochs):
        order = torch.randperm(len(target))
        for batch in order.split(64):
            loss = nn.functional.cross_entropy(net(camera[batch], lidar[batch]), target[batch])
            opt.zero_grad()
            loss.backward()
            opt.step()
        print(f"epoch {epoch}: loss {loss.item():.3f}")
    envs = cavenav.VectorCaveEnv(num_envs=args.envs, suite=args.suite)
    obs, _ = envs.reset(seed=7)
    outcomes = []
    with torch.no_grad():
        while len(outcomes) < args.envs:
            logits = net(torch.from_numpy(obs["camera"]), torch.from_numpy(obs["lidar"]))
            obs, _, terminated, truncated, info = envs.step(logits.argmax(1).numpy())
            outcomes += list(info["outcome"][terminated | truncated])
    print(f"success rate over {len(outcomes)} episodes: {outcomes.count('goal') / len(outcomes):.0%}")


if __name__ == "__main__":
    main()
