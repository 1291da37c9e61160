#!/usr/bin/python3
"""PyTorch twin of nn_bench's "gru_mlp_fwd_bwd" row (lib/nn/bench.cpp, SequenceModel): x/y priors with
GRUCell(120, 120), joint posterior MLP on [h_x, h_y, e_t] (1264 -> 240 -> 80), KL with free nats 3, and the
reward MLP 140 -> 400 -> 400 -> 1 over all B x L features. Forward + backward on batch x length frames.
Usage: gru_mlp.py THREADS [REPEATS] [BATCH] [LENGTH]; prints one JSON line like nn_bench --json.
"""
import json, sys, time
import torch
import torch.nn as nn
import torch.nn.functional as F

threads = int(sys.argv[1]); reps = int(sys.argv[2]) if len(sys.argv) > 2 else 5
B = int(sys.argv[3]) if len(sys.argv) > 3 else 50; L = int(sys.argv[4]) if len(sys.argv) > 4 else 50
torch.set_num_threads(threads)
torch.manual_seed(0)
mlp = lambda i, h, o: nn.Sequential(nn.Linear(i, h), nn.ELU(), nn.Linear(h, o))
x_in, x_gru, x_out = nn.Linear(26, 120), nn.GRUCell(120, 120), mlp(120, 120, 40)
y_in, y_gru, y_out = nn.Linear(20, 120), nn.GRUCell(120, 120), mlp(120, 120, 40)
post = mlp(1264, 240, 80)
reward = nn.Sequential(nn.Linear(140, 400), nn.ELU(), nn.Linear(400, 400), nn.ELU(), nn.Linear(400, 1))
mods = [x_in, x_gru, x_out, y_in, y_gru, y_out, post, reward]
params = [p for m in mods for p in m.parameters()]
embeds = torch.rand(L, B, 1024) * 2 - 1
actions = torch.rand(L, B, 6) * 2 - 1

def kl(mq, sq, mp, sp):
    return (torch.log(sp / sq) + (sq ** 2 + (mq - mp) ** 2) / (2 * sp ** 2) - 0.5).sum(-1)

def step():
    for p in params:
        p.grad = None
    hx = torch.zeros(B, 120); hy = hx; sx = torch.zeros(B, 20); sy = sx
    kls, feats = [], []
    for t in range(L):
        hx = x_gru(F.elu(x_in(torch.cat([sx, actions[t]], 1))), hx)
        hy = y_gru(F.elu(y_in(sy)), hy)
        pmx, prx = x_out(hx).chunk(2, 1); pmy, pry = y_out(hy).chunk(2, 1)
        mean, raw = post(torch.cat([hx, hy, embeds[t]], 1)).chunk(2, 1)
        mx, my = mean.chunk(2, 1); rx, ry = raw.chunk(2, 1)
        sqx, sqy = F.softplus(rx) + 0.1, F.softplus(ry) + 0.1
        sx = mx + sqx * torch.randn_like(mx); sy = my + sqy * torch.randn_like(my)
        kls.append(kl(mx, sqx, pmx, F.softplus(prx) + 0.1) + kl(my, sqy, pmy, F.softplus(pry) + 0.1))
        feats.append(torch.cat([hx, sx], 1))
    r = reward(torch.stack(feats).reshape(B * L, 140))
    loss = torch.stack(kls).clamp(min=3.0).mean() + r.square().mean()
    loss.backward()

step()  # two warm-ups, as ours (lib/nn/bench.cpp time_runs)
step()
ts = []
for _ in range(reps):
    t0 = time.perf_counter(); step(); ts.append(time.perf_counter() - t0)
ts.sort()
print(json.dumps({"name": "gru_mlp_fwd_bwd", "frames": B * L, "threads": threads, "ms": 1000 * ts[len(ts) // 2],
                  "impl": "pytorch " + torch.__version__}))
