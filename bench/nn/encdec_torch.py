#!/usr/bin/python3
"""PyTorch twins of two `denoise bench nn` rows (lib/nn/bench.cpp), timed like ours (median after two warm-ups).

  encdec_torch.py encdec FRAMES THREADS [REPEATS]   "encoder_decoder_fwd_bwd": the paper's 64x64 conv encoder
      (4 convs 4x4 stride 2, 32..256 channels, ReLU, Linear 1024 -> 1024) and decoder (Linear 280 -> 1024, ReLU,
      transposed convs 5, 5, 6, 6 with stride 2, ReLU between), loss sum((rec - obs)^2) * 0.5 / N + mean(e^2),
      forward and backward on FRAMES random frames
  encdec_torch.py matmul THREADS [REPEATS]          "matmul_1024": one 1024^3 fp32 matmul

Prints one JSON line {"name": ..., "frames": ..., "threads": ..., "ms": ...} like `denoise bench nn --json`.
"""
import json
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


def timed(run, repeats):
    run()  # two warm-ups, as ours (lib/nn/bench.cpp time_runs)
    run()
    ms = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        ms.append(1000.0 * (time.perf_counter() - t0))
    return statistics.median(ms)


def encdec(frames, threads, repeats):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    convs = nn.ModuleList([nn.Conv2d(i, o, 4, 2) for i, o in ((3, 32), (32, 64), (64, 128), (128, 256))])
    enc_fc, dec_fc = nn.Linear(1024, 1024), nn.Linear(280, 1024)
    deconvs = nn.ModuleList([nn.ConvTranspose2d(i, o, k, 2) for i, o, k in ((1024, 128, 5), (128, 64, 5), (64, 32, 6), (32, 3, 6))])
    params = [p for m in (convs, enc_fc, dec_fc, deconvs) for p in m.parameters()]
    obs = torch.rand(frames, 3, 64, 64) - 0.5
    feat = torch.rand(frames, 280) * 2 - 1

    def step():
        for p in params:
            p.grad = None
        e = obs
        for c in convs:
            e = F.relu(c(e))
        e = enc_fc(e.reshape(frames, 1024))
        d = F.relu(dec_fc(feat)).reshape(frames, 1024, 1, 1)
        for dc in deconvs[:-1]:
            d = F.relu(dc(d))
        rec = deconvs[-1](d)
        loss = ((rec - obs) ** 2).sum() * (0.5 / frames) + (e ** 2).mean()
        loss.backward()

    return {"name": "encoder_decoder_fwd_bwd", "frames": frames, "threads": threads, "ms": timed(step, repeats)}


def matmul(threads, repeats):
    torch.set_num_threads(threads)
    a, b = torch.rand(1024, 1024), torch.rand(1024, 1024)
    return {"name": "matmul_1024", "frames": 0, "threads": threads, "ms": timed(lambda: a @ b, repeats)}


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("encdec", "matmul"):
        sys.exit(__doc__)
    if sys.argv[1] == "encdec":
        row = encdec(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]) if len(sys.argv) > 4 else 5)
    else:
        row = matmul(int(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else 5)
    row["impl"] = "pytorch"
    print(json.dumps(row))
