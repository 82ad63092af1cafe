"""Train a tiny PyTorch MLP on `ego_future` from a carp cache (the README example).
Usage: python3 py/examples/train_mlp.py CACHE [EPOCHS]"""
import sys

import torch

import carp
from carp.torch import CarpDataset

cache, epochs = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 3
cfg = carp.Cache(cache).feature_config
h1, t = cfg["history_frames"], cfg["future_steps"]
ds = CarpDataset(cache, batch_size=64, split="train", seed=0)
dl = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2)
mlp = torch.nn.Sequential(torch.nn.Linear(h1 * 10, 256), torch.nn.ReLU(), torch.nn.Linear(256, t * 3))
opt = torch.optim.Adam(mlp.parameters(), lr=1e-3)
for epoch in range(epochs):
    ds.set_epoch(epoch)  # reshuffle, as the Rust trainer's epoch `epoch`
    total, n = 0.0, 0
    for b in dl:
        x = (b["ego_history"] * b["ego_history_mask"][..., None]).flatten(1)
        y, m = b["ego_future"], b["ego_future_mask"]  # [B, T, 3] x, y, heading; [B, T]
        err = ((mlp(x).view(-1, t, 3) - y) ** 2).sum(-1)
        loss = (err * m).sum() / m.sum().clamp(min=1)
        opt.zero_grad(), loss.backward(), opt.step()
        total, n = total + loss.item(), n + 1
    print(f"epoch {epoch}: mean train loss {total / max(n, 1):.3f} over {n} batches")
