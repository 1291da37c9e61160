#!/usr/bin/python3
"""region_fit_torch: the PyTorch twin of `region_fit --autoencoder` (bench/train/region_fit.cpp).

Is the conv autoencoder's failure to learn the squares in front of the wave ours (a bug in lib/nn) or the
networks' own? This trains the same conv encoder and decoder (the official Denoised MDP code's, at
region_fit's widths) on the same episodes, written by `region_fit --save-data FILE`, with the same loss
(0.5 * summed squared error per frame), batch (8 chunks of 10 frames), Adam (lr 6e-4, eps 1e-7) and global
gradient-norm clip (100), and prints the held-out foreground / background MSE in region_fit's format.

  build/bin/region_fit --seed 11 --save-data /tmp/wave.rfd [--backdrop static|gray] [--clean]
  /usr/bin/python3 bench/train/region_fit_torch.py /tmp/wave.rfd --updates 1500 --eval-every 250 \
      --embedding 256 --decoder-hidden 256 [--elu] [--seed S]

Use Debian's python3-torch (/usr/bin/python3); torch is the yardstick, never a dependency.
"""
import argparse
import struct

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


def load(path):
    with open(path, "rb") as f:
        if f.read(4) != b"RFD1":
            raise SystemExit(f"{path}: not a region_fit --save-data file")
        n_train, n_test, steps, size = struct.unpack("<4i", f.read(16))
        frame_bytes = steps * size * size * 3
        frames = np.frombuffer(f.read((n_train + n_test) * frame_bytes), np.uint8)
        frames = frames.reshape(n_train + n_test, steps, size, size, 3)
        masks = np.frombuffer(f.read(n_test * steps * size * size), np.uint8).reshape(n_test, steps, size, size)
    return frames[:n_train], frames[n_train:], masks


def to_input(frames):  # uint8 [..., S, S, 3] -> float [N, 3, S, S] in [-0.5, 0.5] (frames_to_model_input)
    x = torch.from_numpy(np.ascontiguousarray(frames.reshape(-1, *frames.shape[-3:]))).float()
    return x.permute(0, 3, 1, 2) / 255.0 - 0.5


class Encoder(nn.Module):
    def __init__(self, depth, embedding, act):
        super().__init__()
        ch = [3, depth, 2 * depth, 4 * depth, 8 * depth]
        self.convs = nn.ModuleList(nn.Conv2d(ch[i], ch[i + 1], 4, 2) for i in range(4))
        self.out = nn.Linear(8 * depth * 4, embedding)
        self.act = act

    def forward(self, x):
        for conv in self.convs:
            x = self.act(conv(x))
        return self.out(x.flatten(1))


class Decoder(nn.Module):
    def __init__(self, embedding, hidden, depth, act):
        super().__init__()
        self.inp = nn.Linear(embedding, hidden)
        spec = [(hidden, 4 * depth, 5), (4 * depth, 2 * depth, 5), (2 * depth, depth, 6), (depth, 3, 6)]
        self.deconvs = nn.ModuleList(nn.ConvTranspose2d(i, o, k, 2) for i, o, k in spec)
        self.act = act

    def forward(self, z):
        h = self.act(self.inp(z)).view(z.shape[0], -1, 1, 1)  # the official code's ReLU after the FC
        for deconv in self.deconvs[:-1]:
            h = self.act(deconv(h))
        return self.deconvs[-1](h)


def region_mse(recon, frames, mask):
    target = to_input(frames)
    sq = ((recon - target) ** 2).sum(1)  # [N, S, S], over channels
    m = torch.from_numpy(mask.reshape(-1, *mask.shape[-2:]).astype(bool))
    return (sq[m].sum() / (3 * m.sum())).item(), (sq[~m].sum() / (3 * (~m).sum())).item()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--updates", type=int, default=1500)
    ap.add_argument("--eval-every", type=int, default=250)
    ap.add_argument("--depth", type=int, default=8)
    ap.add_argument("--embedding", type=int, default=64)
    ap.add_argument("--decoder-hidden", type=int, default=64)
    ap.add_argument("--lr", type=float, default=6e-4)
    ap.add_argument("--elu", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    rng = np.random.default_rng(a.seed)
    train, test, test_masks = load(a.data)
    steps = train.shape[1]
    act = F.elu if a.elu else F.relu
    enc, dec = Encoder(a.depth, a.embedding, act), Decoder(a.embedding, a.decoder_hidden, a.depth, act)
    params = list(enc.parameters()) + list(dec.parameters())
    opt = torch.optim.Adam(params, lr=a.lr, eps=1e-7)

    def evaluate(u):
        with torch.no_grad():
            held = [region_mse(dec(enc(to_input(test[i]))), test[i], test_masks[i]) for i in range(len(test))]
        fg, bg = np.mean([h[0] for h in held]), np.mean([h[1] for h in held])
        print(f"update {u:5d}  fg {fg:.4f}  bg {bg:.4f}  (torch autoencoder)", flush=True)

    evaluate(0)
    for u in range(1, a.updates + 1):
        chunks = []
        for _ in range(8):
            e, start = rng.integers(len(train)), rng.integers(steps - 10 + 1)
            chunks.append(train[e, start:start + 10])
        x = to_input(np.stack(chunks))
        loss = 0.5 * ((dec(enc(x)) - x) ** 2).sum() / x.shape[0]
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(params, 100.0)
        opt.step()
        if u % a.eval_every == 0 or u == a.updates:
            evaluate(u)


if __name__ == "__main__":
    main()
