#!/usr/bin/python3
"""PyTorch reference of denoise's benchmarked updates: the world-model update and the policy update.

The yardstick of `denoise bench train --torch`, never a dependency of the product. It is written from
denoise's own definitions (lib/model, lib/agent; algorithm.md), layer for layer and in the same order of
random draws, so that on the same case it computes the same losses:

  denoise_torch.py check CASE [--rtol R]     compare our losses, gradient norms and updated parameters
                                              with the ones recorded in CASE; exit 1 on a mismatch
  denoise_torch.py time CASE --mode model|policy --threads T --repeats R
                                              time the update (median of R after two warm-ups) and print
                                              one line 'RESULT {"median_s": ..., "peak_rss_mib": ...}'

CASE is written by dn_bench_train_write_case (`denoise bench train --write-case FILE`): a safetensors file
with the parameters before ("before.*") and after ("after.*") one model and one policy update, the synthetic
batch, the policy's start states, and as metadata the resolved config (TOML), the seed of the noise stream
and denoise's loss terms. Random draws come from a Python copy of denoise's Rng (xoshiro256** with polar
Box-Muller, lib/core/rng.h), so both sides sample the same noise.

Runs with Debian's python3-torch (1.13); OpenBLAS (libopenblas0-pthread) is its fastest CPU BLAS.
"""
import argparse
import json
import math
import resource
import statistics
import struct
import sys
import time
import tomllib

import torch
import torch.nn as nn
import torch.nn.functional as F

LOG_2PI = math.log(2.0 * math.pi)
MASK = (1 << 64) - 1


# ---- denoise's random streams (lib/core/rng.h) ----

def splitmix64(state):
    state = (state + 0x9E3779B97F4A7C15) & MASK
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return state, z ^ (z >> 31)


class Rng:
    """xoshiro256** seeded by SplitMix64; normals by the polar Box-Muller method, pairs cached."""

    def __init__(self, seed):
        s = seed
        self.state = []
        for _ in range(4):
            s, w = splitmix64(s)
            self.state.append(w)
        self.spare = None

    def next_u64(self):
        s = self.state
        rotl = lambda x, k: ((x << k) | (x >> (64 - k))) & MASK
        result = (rotl((s[1] * 5) & MASK, 7) * 9) & MASK
        t = (s[1] << 17) & MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = rotl(s[3], 45)
        return result

    def uniform(self):
        return (self.next_u64() >> 11) * (2.0 ** -53)

    def normal(self):
        if self.spare is not None:
            v, self.spare = self.spare, None
            return v
        while True:
            u = 2.0 * self.uniform() - 1.0
            v = 2.0 * self.uniform() - 1.0
            s = u * u + v * v
            if 0.0 < s < 1.0:
                break
        f = math.sqrt(-2.0 * math.log(s) / s)
        self.spare = v * f
        return u * f

    def standard_normal(self, shape):
        n = math.prod(shape)
        return torch.tensor([self.normal() for _ in range(n)], dtype=torch.float32).reshape(shape)


class FastNoise:
    """For timing only: torch's own normals (the Python stream would dominate the measured time)."""

    def standard_normal(self, shape):
        return torch.randn(shape)


# ---- safetensors (the format is a JSON header and raw little-endian arrays) ----

def load_safetensors(path, keep=lambda name: True):
    """Tensors (views of one buffer: the file is held in memory once) and metadata; `keep` filters names."""
    with open(path, 'rb') as f:
        data = bytearray(f.read())
    (n,) = struct.unpack('<Q', data[:8])
    header = json.loads(bytes(data[8:8 + n]))
    meta = header.pop('__metadata__', {})
    base = 8 + n
    tensors = {}
    for name, info in header.items():
        if not keep(name):
            continue
        dtype, size = {'F32': (torch.float32, 4), 'U8': (torch.uint8, 1)}.get(info['dtype'], (None, 0))  # U8: frames
        if dtype is None:
            raise SystemExit(f'{path}: tensor {name} is {info["dtype"]}, expected F32 or U8')
        a, b = info['data_offsets']
        t = torch.frombuffer(data, dtype=dtype, count=(b - a) // size, offset=base + a)
        tensors[name] = t.reshape(info['shape'])
    return tensors, meta


# ---- the networks (lib/model/conv_nets.cpp, rssm.cpp, world_model.cpp; lib/agent/actor_critic.cpp) ----

class ChannelNorm(nn.Module):
    """LayerNorm over axis 1 with a learned gain and bias (lib/nn/ops_norm.cpp, eps 1e-3)."""

    def __init__(self, channels, eps=1e-3):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.eps = eps

    def forward(self, x):
        mean = x.mean(1, keepdim=True)
        var = ((x - mean) ** 2).mean(1, keepdim=True)
        shape = [1, -1] + [1] * (x.dim() - 2)
        return (x - mean) / torch.sqrt(var + self.eps) * self.weight.view(shape) + self.bias.view(shape)


def activation(name):
    return F.elu if name == 'elu' else F.relu


class Encoder(nn.Module):
    def __init__(self, image_size, depth, embedding, act, norm):
        super().__init__()
        ch = [3, depth, 2 * depth, 4 * depth, 8 * depth]
        convs = [nn.Conv2d(ch[i], ch[i + 1], 4, 2) for i in range(4)]
        if image_size == 96:
            convs.append(nn.Conv2d(8 * depth, 8 * depth, 3, 1))
        for i, c in enumerate(convs):
            self.add_module(f'conv{i}', c)
        self.convs = convs
        self.norms = [ChannelNorm(c.out_channels) for c in convs] if norm else []
        for i, m in enumerate(self.norms):
            self.add_module(f'norm{i}', m)
        self.flat = 8 * depth * 2 * 2
        self.out = nn.Linear(self.flat, embedding)
        self.act = activation(act)

    def forward(self, x):
        for i, c in enumerate(self.convs):
            x = c(x)
            if self.norms:
                x = self.norms[i](x)
            x = self.act(x)
        return self.out(x.reshape(x.shape[0], self.flat))


class Decoder(nn.Module):
    def __init__(self, image_size, feature, hidden, depth, act, norm, out_channels=3):
        super().__init__()
        self.hidden = hidden
        self.add_module('in', nn.Linear(feature, hidden))
        if image_size == 64:
            layers = [(hidden, 4 * depth, 5, 2), (4 * depth, 2 * depth, 5, 2), (2 * depth, depth, 6, 2),
                      (depth, out_channels, 6, 2)]
        else:
            layers = [(hidden, 4 * depth, 3, 1), (4 * depth, 4 * depth, 5, 2), (4 * depth, 2 * depth, 5, 2),
                      (2 * depth, depth, 6, 2), (depth, out_channels, 6, 2)]
        self.deconvs = [nn.ConvTranspose2d(i, o, k, s) for i, o, k, s in layers]
        for i, d in enumerate(self.deconvs):
            self.add_module(f'deconv{i}', d)
        self.norms = []
        if norm:
            self.norms = [ChannelNorm(hidden)] + [ChannelNorm(o) for _, o, _, _ in layers[:-1]]
            self.add_module('norm_in', self.norms[0])
            for i, m in enumerate(self.norms[1:]):
                self.add_module(f'norm{i}', m)
        self.act = activation(act)

    def hidden_layer(self, layer, i, x):
        x = layer(x)
        if self.norms:
            x = self.norms[i](x)
        return self.act(x)

    def forward(self, f):
        h = self.hidden_layer(getattr(self, 'in'), 0, f).reshape(f.shape[0], self.hidden, 1, 1)
        for i, d in enumerate(self.deconvs[:-1]):
            h = self.hidden_layer(d, i + 1, h)
        return self.deconvs[-1](h)


def mlp(inp, hidden, out, activation='elu'):
    """denoise's nn::MLP: Linear layers named 0, 2, 4, ... with the activation ('elu' or 'relu') between them."""
    layers, width = [], inp
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU() if activation == 'relu' else nn.ELU()]
        width = h
    layers.append(nn.Linear(width, out))
    return nn.Sequential(*layers)


class Sizes:
    def __init__(self, c):
        self.xb, self.xs = c['model.x.belief_size'], c['model.x.state_size']
        self.yb, self.ys = c['model.y.belief_size'], c['model.y.state_size']
        self.zb, self.zs = c['model.z.belief_size'], c['model.z.state_size']
        self.z_uses_y = c['model.z.prior_uses_y']
        self.has_y, self.has_z = self.ys > 0, self.zs > 0
        self.xf, self.yf, self.zf = self.xb + self.xs, self.yb + self.ys, self.zb + self.zs
        self.full = self.xf + (self.yf if self.has_y else 0) + (self.zf if self.has_z else 0)


class Transition(nn.Module):
    def __init__(self, s, action_dim, embedding, min_std):
        super().__init__()
        self.s, self.min_std = s, min_std
        self.x_prior_in = nn.Linear(s.xs + action_dim, s.xb)
        self.x_gru = nn.GRUCell(s.xb, s.xb)
        self.x_prior_hidden = nn.Linear(s.xb, s.xb)
        self.x_prior_out = nn.Linear(s.xb, 2 * s.xs)
        if s.has_y:
            self.y_prior_in = nn.Linear(s.ys, s.yb)
            self.y_gru = nn.GRUCell(s.yb, s.yb)
            self.y_prior_hidden = nn.Linear(s.yb, s.yb)
            self.y_prior_out = nn.Linear(s.yb, 2 * s.ys)
        if s.has_z:
            self.z_prior_in = nn.Linear(s.xf + s.zs + action_dim + (s.yf if s.z_uses_y else 0), s.zb)
            self.z_prior_in2 = nn.Linear(s.zb, s.zb)
            self.z_gru = nn.GRUCell(s.zb, s.zb)
            self.z_prior_hidden = nn.Linear(s.zb, s.zb)
            self.z_prior_out = nn.Linear(s.zb, 2 * s.zs)
        # The joint posterior's hidden width is xb + yb (rssm.cpp; disabled parts have size 0).
        self.xy_posterior_hidden = nn.Linear(s.xb + s.yb + s.zb + s.zs + embedding, s.xb + s.yb)
        self.xy_posterior_out = nn.Linear(s.xb + s.yb, 2 * s.xs + 2 * s.ys)
        if s.has_z:
            self.z_posterior_hidden = nn.Linear(s.xf + (s.yf if s.has_y else 0) + s.zb + embedding, s.zb)
            self.z_posterior_out = nn.Linear(s.zb, 2 * s.zs)

    def gaussian(self, mean, raw):
        return mean, F.softplus(raw) + self.min_std

    def head(self, hidden, out, belief):
        m, r = out(F.elu(hidden(belief))).chunk(2, 1)
        return self.gaussian(m, r)

    def x_prior_belief(self, hx, sx, action):
        return self.x_gru(F.elu(self.x_prior_in(torch.cat([sx, action], 1))), hx)

    def observe_step(self, prev, action, embedding, rng):
        s, nxt, d = self.s, {}, {}
        nxt['hx'] = self.x_prior_belief(prev['hx'], prev['sx'], action)
        d['prior_x'] = self.head(self.x_prior_hidden, self.x_prior_out, nxt['hx'])
        if s.has_y:
            nxt['hy'] = self.y_gru(F.elu(self.y_prior_in(prev['sy'])), prev['hy'])
            d['prior_y'] = self.head(self.y_prior_hidden, self.y_prior_out, nxt['hy'])
        inputs = [nxt['hx']] + ([nxt['hy']] if s.has_y else []) + ([prev['hz'], prev['sz']] if s.has_z else [])
        means, raws = self.xy_posterior_out(F.elu(self.xy_posterior_hidden(torch.cat(inputs + [embedding], 1)))).chunk(2, 1)
        if s.has_y:
            mx, my = means.split([s.xs, s.ys], 1)
            rx, ry = raws.split([s.xs, s.ys], 1)
            d['post_x'], d['post_y'] = self.gaussian(mx, rx), self.gaussian(my, ry)
            nxt['sx'] = d['post_x'][0] + d['post_x'][1] * rng.standard_normal(mx.shape)
            nxt['sy'] = d['post_y'][0] + d['post_y'][1] * rng.standard_normal(my.shape)
        else:
            d['post_x'] = self.gaussian(means, raws)
            nxt['sx'] = d['post_x'][0] + d['post_x'][1] * rng.standard_normal(means.shape)
        if s.has_z:
            zin = [nxt['hx'], nxt['sx'], prev['sz'], action] + ([nxt['hy'], nxt['sy']] if s.z_uses_y else [])
            u = F.elu(self.z_prior_in2(F.elu(self.z_prior_in(torch.cat(zin, 1)))))
            nxt['hz'] = self.z_gru(u, prev['hz'])
            d['prior_z'] = self.head(self.z_prior_hidden, self.z_prior_out, nxt['hz'])
            pin = [nxt['hx'], nxt['sx']] + ([nxt['hy'], nxt['sy']] if s.has_y else []) + [nxt['hz'], embedding]
            d['post_z'] = self.head(self.z_posterior_hidden, self.z_posterior_out, torch.cat(pin, 1))
            nxt['sz'] = d['post_z'][0] + d['post_z'][1] * rng.standard_normal(d['post_z'][0].shape)
        return nxt, d

    def imagine_step(self, hx, sx, action, rng):
        hx = self.x_prior_belief(hx, sx, action)
        m, sd = self.head(self.x_prior_hidden, self.x_prior_out, hx)
        return hx, m + sd * rng.standard_normal(m.shape)

    def x_prior_parameters(self):
        return [p for m in (self.x_prior_in, self.x_gru, self.x_prior_hidden, self.x_prior_out) for p in m.parameters()]


def kl_sum(mq, sq, mp, sp):
    ratio = (sq / sp) ** 2
    return ((ratio + ((mq - mp) / sp) ** 2 - 1.0 - torch.log(ratio)) * 0.5).sum(-1)


class WorldModel(nn.Module):
    def __init__(self, c, action_dim, image_size):
        super().__init__()
        self.c, self.s, self.image_size = c, Sizes(c), image_size
        act, norm = c['model.cnn_activation'], c['model.cnn_norm'] == 'channel'
        depth, emb = c['model.cnn_depth'], c['model.embedding_size']
        self.encoder = Encoder(image_size, depth, emb, act, norm)
        self.transition = Transition(self.s, action_dim, emb, c['model.min_std'])
        self.decoder = Decoder(image_size, self.s.full, c['model.decoder_hidden'], depth, act, norm)
        rh = c['model.reward_hidden']
        self.reward_x = mlp(self.s.xf, [rh, rh], 1)
        if self.s.has_y:
            self.reward_y = mlp(self.s.yf, [rh, rh], 1)

    def observe(self, images, actions, rewards, rng):
        """The loss of world_model.cpp's observe, its terms, and the posterior x features [T*B, xf]."""
        c, s = self.c, self.s
        T, B = actions.shape[0], actions.shape[1]
        emb = self.encoder(images).reshape(T, B, -1)
        state = {'hx': torch.zeros(B, s.xb), 'sx': torch.zeros(B, s.xs)}
        if s.has_y:
            state.update(hy=torch.zeros(B, s.yb), sy=torch.zeros(B, s.ys))
        if s.has_z:
            state.update(hz=torch.zeros(B, s.zb), sz=torch.zeros(B, s.zs))
        balance = c['model.kl.balance']

        def kl(post, prior):
            if balance <= 0:
                return kl_sum(*post, *prior)
            to_prior = kl_sum(post[0].detach(), post[1].detach(), *prior)
            to_post = kl_sum(*post, prior[0].detach(), prior[1].detach())
            return to_prior * balance + to_post * (1.0 - balance)

        posts, kls = [], {'x': [], 'y': [], 'z': []}
        for t in range(T):
            state, d = self.transition.observe_step(state, actions[t], emb[t], rng)
            posts.append(state)
            kls['x'].append(kl(d['post_x'], d['prior_x']))
            if s.has_y:
                kls['y'].append(kl(d['post_y'], d['prior_y']))
            if s.has_z:
                kls['z'].append(kl(d['post_z'], d['prior_z']))
        full = [torch.cat([p['hx'], p['sx']] + ([p['hy'], p['sy']] if s.has_y else []) +
                          ([p['hz'], p['sz']] if s.has_z else []), 1) for p in posts]
        xf = torch.cat([torch.cat([p['hx'], p['sx']], 1) for p in posts], 0)
        decoded = self.decoder(torch.cat(full, 0))
        rx = self.reward_x(xf)
        predicted = rx
        if s.has_y:
            predicted = predicted + self.reward_y(torch.cat([torch.cat([p['hy'], p['sy']], 1) for p in posts], 0))
        pixels = 3.0 * self.image_size ** 2
        obs_sq = ((decoded - images) ** 2).sum()
        obs_nll = obs_sq * (0.5 / (T * B)) + 0.5 * pixels * LOG_2PI
        rew_sq = ((predicted - rewards.reshape(T * B, 1)) ** 2).mean()
        reward_nll = rew_sq * 0.5 + 0.5 * LOG_2PI

        def kl_mean(k, free_nats):
            return (k.clamp(min=free_nats) if free_nats > 0 else k).mean()

        alpha, beta_x = c['model.kl.alpha'], c['model.kl.beta_x']
        beta_fn = beta_x if c['model.kl.beta_free_nats_x'] < 0 else c['model.kl.beta_free_nats_x']
        klx = torch.stack(kls['x'], 0)
        scale = c['model.reward_scale']
        loss = obs_nll + (reward_nll if scale == 1.0 else reward_nll * scale) + \
            kl_mean(klx, c['model.kl.free_nats_x']) * (alpha * beta_fn)
        if beta_fn < beta_x:
            loss = loss + klx.mean() * (alpha * (beta_x - beta_fn))
        terms = {'total': None, 'obs_nll': obs_nll.item(), 'reward_nll': reward_nll.item(), 'kl_x': klx.mean().item(),
                 'obs_mse': obs_sq.item() / (T * B * pixels), 'reward_mse': rew_sq.item()}
        for part in 'yz':
            if getattr(s, 'has_' + part):
                k = torch.stack(kls[part], 0)
                loss = loss + kl_mean(k, c[f'model.kl.free_nats_{part}']) * (alpha * c[f'model.kl.beta_{part}'])
                terms['kl_' + part] = k.mean().item()
        terms['total'] = loss.item()
        return loss, terms, xf.detach()


class Actor(nn.Module):
    def __init__(self, c, xf, action_dim):
        super().__init__()
        self.net = mlp(xf, [c['policy.hidden']] * c['policy.actor_layers'], 2 * action_dim)
        self.mean_scale = c['policy.mean_scale']
        self.raw_init_std = math.log(math.expm1(c['policy.init_std']))
        self.min_std = c['policy.min_std']

    def forward(self, x):
        m, r = self.net(x).chunk(2, 1)
        return torch.tanh(m / self.mean_scale) * self.mean_scale, F.softplus(r + self.raw_init_std) + self.min_std


def tanh_normal_log_prob_sum(u, mean, std):
    normal = -(((u - mean) / std) ** 2 * 0.5 + torch.log(std)) - 0.5 * LOG_2PI
    log_det = (-u - F.softplus(u * -2.0) + math.log(2.0)) * 2.0
    return (normal - log_det).sum(-1)


def lambda_returns(rewards, values, discount, lam):
    H = rewards.shape[0]
    out = [None] * (H - 1)
    nxt = values[H - 1]
    for k in range(H - 2, -1, -1):
        target = values[k + 1] if k == H - 2 else values[k + 1] * (1.0 - lam) + nxt * lam
        nxt = rewards[k] + target * discount
        out[k] = nxt
    return torch.stack(out, 0)


class Learner:
    """The world model, the actor and the value with their Adams: one training iteration of trainer.cpp."""

    def __init__(self, c, action_dim, image_size):
        self.c = c
        self.model = WorldModel(c, action_dim, image_size)
        xf = self.model.s.xf
        self.actor = Actor(c, xf, action_dim)
        self.value = mlp(xf, [c['policy.hidden']] * c['policy.value_layers'], 1)
        eps = c['model.adam_eps']
        self.model_opt = torch.optim.Adam(self.model.parameters(), lr=c['model.lr'], eps=eps)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c['policy.actor_lr'], eps=eps)
        self.value_opt = torch.optim.Adam(self.value.parameters(), lr=c['policy.value_lr'], eps=eps)

    def named_parameters(self):
        # denoise's checkpoint names (train/networks.h): by component, family and learner.
        for prefix, m in (('model.rssm.', self.model), ('policy.backprop.actor.', self.actor),
                          ('policy.backprop.value.', self.value)):
            for name, p in m.named_parameters():
                yield prefix + name, p

    def load(self, tensors, prefix):
        own = dict(self.named_parameters())
        names = {n[len(prefix):] for n in tensors if n.startswith(prefix)}
        if names != set(own):
            raise SystemExit(f'parameter names differ: only in the case {sorted(names - set(own))[:5]}, '
                             f'only here {sorted(set(own) - names)[:5]}')
        with torch.no_grad():
            for name, p in own.items():
                t = tensors[prefix + name]
                if tuple(t.shape) != tuple(p.shape):
                    raise SystemExit(f'{name}: shape {tuple(t.shape)} in the case, {tuple(p.shape)} here')
                p.copy_(t)

    def model_update(self, images, actions, rewards, rng):
        self.model_opt.zero_grad()
        loss, terms, xf = self.model.observe(images, actions, rewards, rng)
        loss.backward()
        terms['grad_norm'] = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.c['model.grad_clip']).item()
        self.model_opt.step()
        return terms, xf

    def policy_update(self, start, rng):
        c, s = self.c, self.model.s
        H, n = c['policy.horizon'], start.shape[0]
        tr = self.model.transition
        h, st = start.split([s.xb, s.xs], 1)
        entropy_coef = c['policy.actor_entropy']
        imagined, entropies = [], []
        for k in range(H):
            mean, std = self.actor(torch.cat([h, st], 1).detach())
            u = mean + std * rng.standard_normal(mean.shape)
            if entropy_coef > 0 and k < H - 1:
                entropies.append(-tanh_normal_log_prob_sum(u, mean, std))
            h, st = tr.imagine_step(h, st, torch.tanh(u), rng)
            imagined.append(torch.cat([h, st], 1))
        features = torch.cat(imagined, 0)
        rewards = self.model.reward_x(features).reshape(H, n)
        values = self.value(features).reshape(H, n)
        returns = lambda_returns(rewards, values, c['policy.discount'], c['policy.lambda'])
        weights = torch.tensor([c['policy.discount'] ** k for k in range(H - 1)], dtype=torch.float32).reshape(H - 1, 1)
        objective = returns
        terms = {}
        if entropy_coef > 0:
            entropy = torch.stack(entropies, 0)
            terms['entropy'] = entropy.mean().item()
            objective = returns + entropy * entropy_coef
        actor_loss = -(weights * objective).mean()
        # Only the actor learns from this loss (denoise freezes the transition, r_x and the value).
        grads = torch.autograd.grad(actor_loss, list(self.actor.parameters()))
        for p, g in zip(self.actor.parameters(), grads):
            p.grad = g
        terms['actor_grad_norm'] = torch.nn.utils.clip_grad_norm_(self.actor.parameters(), c['policy.grad_clip']).item()
        self.actor_opt.step()
        terms['actor_loss'] = actor_loss.item()
        terms['imagined_reward'] = rewards.mean().item()
        v = self.value(features.detach()).reshape(H, n)[:H - 1]
        value_loss = (weights * (v - returns.detach()) ** 2).mean() * 0.5
        self.value_opt.zero_grad()
        value_loss.backward()
        terms['value_grad_norm'] = torch.nn.utils.clip_grad_norm_(self.value.parameters(), c['policy.grad_clip']).item()
        self.value_opt.step()
        terms['value_loss'] = value_loss.item()
        return terms


def flatten(table, prefix=''):
    """TOML's nested tables as denoise's dotted keys ('model.x.belief_size')."""
    out = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(flatten(v, prefix + k + '.'))
        else:
            out[prefix + k] = v
    return out


def load_case(path, with_after=True):
    tensors, meta = load_safetensors(path, lambda name: with_after or not name.startswith('after.'))
    config = flatten(tomllib.loads(meta['config']))
    if config['model.kind'] == 'tia':
        raise SystemExit(f'{path}: a TIA case (model.kind = tia): its reference is tia_torch.py')
    learner = Learner(config, int(meta['action_dim']), int(meta['image_size']))
    learner.load(tensors, 'before.')
    return learner, tensors, meta


def worst_parameter_diff(learner, tensors):
    """The largest |ours - theirs| over the learner's parameters after the update(s), and where."""
    worst, where = 0.0, ''
    for name, p in learner.named_parameters():
        d = (p.detach() - tensors['after.' + name]).abs().max().item()
        if d > worst:
            worst, where = d, name
    return worst, where


class NoiseLevelGradients:
    """Marks the parameter elements whose gradient at some Adam step was at float-noise level (0 < |g| <= 1e-5 of
    its tensor's largest). Adam's first step moves an element by lr g / (|g| + eps): for such elements a
    rounding difference between two correct float32 implementations can decide the direction (up to 2 lr
    apart). TIA's distractor branch sums gradients of the 20000-weighted adversarial term that largely
    cancel; there (quick case, small elements) ours differ from a float64 run of this reference by up to
    ~5e-6 of the tensor's largest gradient (this reference in float32: ~3e-8), enough to flip a few of the
    smallest elements' steps. Denoised MDP's decoder input layer has such elements too once the encoder's
    convolutions sum in another order than torch's (oneDNN's direct convolutions)."""

    def __init__(self, optimizers):
        self.masks = {}
        for opt in optimizers:
            step = opt.step

            def recorded(*a, _step=step, _opt=opt, **k):
                for group in _opt.param_groups:
                    for p in group['params']:
                        if p.grad is not None:
                            g = p.grad.abs()
                            noise = (g > 0) & (g <= 1e-5 * g.max())  # exact zeros are zero on both sides
                            self.masks[p] = self.masks[p] | noise if p in self.masks else noise
                return _step(*a, **k)
            opt.step = recorded

    def worst_parameter_diff(self, learner, tensors):
        """worst_parameter_diff over the other elements; and how many elements were left out of how many."""
        worst, where, left_out, total = 0.0, '', 0, 0
        for name, p in learner.named_parameters():
            d = (p.detach() - tensors['after.' + name]).abs()
            total += d.numel()
            mask = self.masks.get(p)
            if mask is not None:
                left_out += int(mask.sum().item())
                d = d.masked_fill(mask, 0.0)
            m = d.max().item()
            if m > worst:
                worst, where = m, name
        return worst, where, left_out, total


def check(args):
    torch.set_num_threads(args.threads)
    learner, tensors, meta = load_case(args.case)
    noise_level = NoiseLevelGradients([learner.model_opt, learner.actor_opt, learner.value_opt])
    rng = Rng(int(meta['noise_seed']))
    images, actions, rewards = tensors['batch.images'], tensors['batch.actions'], tensors['batch.rewards']
    model_terms, xf = learner.model_update(images, actions, rewards, rng)
    start = tensors['policy.start']
    # The posterior x features ours recorded are the policy's start states: the same within float error.
    start_diff = (xf - start).abs().max().item()
    policy_terms = learner.policy_update(start, rng)
    failures = []

    def compare(name, ours, theirs, rtol, atol=1e-6):
        ok = abs(ours - theirs) <= atol + rtol * abs(ours)
        print(f'{"ok  " if ok else "FAIL"} {name:28s} denoise {ours:.9g}  torch {theirs:.9g}')
        if not ok:
            failures.append(name)

    for key in ('total', 'obs_nll', 'reward_nll', 'kl_x', 'kl_y', 'kl_z', 'grad_norm'):
        if key in model_terms:
            compare('model.' + key, float(meta['model.' + key]), model_terms[key], args.rtol)
    compare('policy.start (max abs diff)', 0.0, start_diff, 0.0, atol=args.atol_params)
    for key in ('actor_loss', 'value_loss', 'actor_grad_norm', 'value_grad_norm', 'imagined_reward', 'entropy'):
        if key in policy_terms:
            compare('policy.' + key, float(meta['policy.' + key]), policy_terms[key], args.rtol)
    # Parameters after both updates: backward, clipping and the three Adam steps; but for the elements whose
    # gradient was at float-noise level at one of their Adam steps (at most 1% of all elements may be).
    worst, where, left_out, total = noise_level.worst_parameter_diff(learner, tensors)
    compare(f'after-update params (max abs diff, {where})', 0.0, worst, 0.0, atol=args.atol_params)
    compare(f'noise-level gradient elements ({left_out} of {total}, left out above)', 0.0, left_out / total, 0.0,
            atol=1e-2)
    if failures:
        print(f'denoise_torch check: {len(failures)} mismatches: {", ".join(failures)}')
        return 1
    print('denoise_torch check: losses, gradient norms and updated parameters agree')
    return 0


def time_update(args, load=None):
    """Times the model or policy update of a case; `load` reads it (default load_case; tia_torch.py passes its own)."""
    torch.set_num_threads(args.threads)
    learner, tensors, meta = (load or load_case)(args.case, with_after=False)
    noise = FastNoise()
    images, actions, rewards = tensors['batch.images'], tensors['batch.actions'], tensors['batch.rewards']
    start = tensors['policy.start']
    if args.mode == 'model':
        run = lambda: learner.model_update(images, actions, rewards, noise)
    else:
        run = lambda: learner.policy_update(start, noise)
    run()  # two warm-ups, as ours (lib/nn/bench.cpp time_runs)
    run()
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print('RESULT ' + json.dumps({'mode': args.mode, 'threads': args.threads, 'repeats': args.repeats,
                                  'median_s': statistics.median(times), 'min_s': min(times), 'peak_rss_mib': peak,
                                  'torch': torch.__version__}))
    return 0


def main(doc=None, check_case=None, load=None):
    """The command line of a reference: `check CASE` and `time CASE --mode model|policy`; another reference
    (tia_torch.py) passes its own docstring, check and case loader."""
    p = argparse.ArgumentParser(description=doc or __doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest='command', required=True)
    c = sub.add_parser('check', help='compare with the losses recorded in the case')
    c.add_argument('case')
    c.add_argument('--rtol', type=float, default=2e-4, help='relative tolerance of losses and norms')
    c.add_argument('--atol-params', type=float, default=1e-4, help='absolute tolerance of states and parameters')
    c.add_argument('--threads', type=int, default=1)
    t = sub.add_parser('time', help='time one update on the case')
    t.add_argument('case')
    t.add_argument('--mode', choices=['model', 'policy'], required=True)
    t.add_argument('--threads', type=int, default=2)
    t.add_argument('--repeats', type=int, default=3)
    args = p.parse_args()
    return (check_case or check)(args) if args.command == 'check' else time_update(args, load)


if __name__ == '__main__':
    sys.exit(main())
