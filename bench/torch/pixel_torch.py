#!/usr/bin/python3
"""PyTorch reference of denoise's model-free pixel baselines: one CURL, DBC or PI-SAC update.

The yardstick of `denoise bench train --torch --rows curl_update,dbc_update,pisac_update`, never a dependency
of the product. Written from denoise's own definitions (lib/agent/pixel_sac.cpp, curl.cpp, dbc.cpp,
pisac.cpp), step for step and in the same order of random draws, so that on the same case it computes the
same losses:

  pixel_torch.py check CASE [--rtol R]   compare our losses, gradient norms, the gradients of every
                                          parameter's last step and the updated parameters with the ones
                                          recorded in CASE; exit 1 on a mismatch
  pixel_torch.py time CASE --threads T --repeats R
                                          time successive updates (median of R after two warm-ups) and
                                          print one line 'RESULT {"median_s": ..., "peak_rss_mib": ...}'

CASE is written by dn_bench_train_write_case with one pixel row's bit (`denoise bench train --rows curl_update
--write-case FILE`): the networks before ("before.*") and after ("after.*") one update, the gradient each
parameter holds after it ("grad.*": that of its last step), the batch ("batch.pixels" [L, B, 3F, S, S] uint8,
"batch.actions" [L, B, A], "batch.rewards" [L, B]; L = 2, PI-SAC 5) and as metadata the resolved config, the
row ("case"), the noise stream's seed and every metric of our update ("pixel.<name>"). The crop offsets,
the SAC samples, DBC's pairing and transition samples and PI-SAC's CEB sample come from a Python copy of
denoise's Rng (denoise_torch.Rng, plus Rng::below), drawn in our order.

The updates (see the headers of lib/agent/pixel_sac.h, curl.h, dbc.h, pisac.h):
  pixel SAC core (CURL, DBC): encoder x / 255, Conv(3F -> n, k3, s2) + (layers - 1) Conv(n, k3, s1), VALID,
    ReLU; Linear -> feature_dim and LayerNorm (eps 1e-5). Critic step y = r + discount (min Q'(f'(o'), a') -
    alpha log pi(a'|o')), a' ~ pi(sg conv(o')) through the actor's own head; L = MSE1 + MSE2 into the Q nets
    and the encoder. Actor step (every update_interval updates) on the updated conv (detached) through the
    frozen Q nets on the detached critic head's features; alpha on mean(alpha sg(-log pi - H)), H = -A,
    Adam beta1 0.5. Polyak (tau_q, tau_encoder) at the same interval. The actor: 2 x hidden ReLU, mean and
    log std = lo + (hi - lo)(tanh(raw) + 1) / 2 in [-10, 2], std = exp.
  CURL: three independent crops per stack (offsets U{0 .. S - K - 1}, dy for every sample, then dx, per
    crop: anchor, positive, next observation); critic, actor, targets; then the bilinear InfoNCE of the
    anchors through the critic encoder against the positives through the (just-updated) target encoder:
    its Adam on the encoder, with double_step a second Adam with its own moments on the same gradient,
    and W's Adam.
  DBC: no crops; critic step; then through the updated encoder h = f(o), T([h, a]) -> mu, sigma, L_T, z = mu
    + sigma eps, L_R, the bisimulation loss over a Fisher-Yates pairing (drawn after eps); one backward of
    bisim_coef L_B + L_T + L_R: encoder Adam, T and R Adams with weight decay; then actor and targets.
  PI-SAC: its own SAC (std = exp(raw), H = -A/2, 0.5 (MSE1 + MSE2), log-alpha loss, the actor on the
    features from before the critic step), after initial_feature_steps; then the CEB with FRN + TLU
    encoders and BatchNorm (training mode) heads; the backward encoder an EMA (0.05) after the CEB step.
"""
import argparse
import json
import math
import os
import resource
import statistics
import sys
import time
import tomllib

import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import denoise_torch as dt  # noqa: E402  (Rng, safetensors, tanh_normal_log_prob_sum, NoiseLevelGradients)

MASK = (1 << 64) - 1
CASES = ('curl_update', 'dbc_update', 'pisac_update')


class Rng(dt.Rng):
    """denoise's Rng with Rng::below (Lemire's method with rejection)."""

    def below(self, n):
        if n == 0:
            return 0
        threshold = ((1 << 64) - n) % n
        while True:
            m = self.next_u64() * n
            if (m & MASK) >= threshold:
                return m >> 64

    def offsets(self, count, bound):
        return torch.tensor([self.below(bound) for _ in range(count)], dtype=torch.int64)

    def permutation(self, n):
        perm = list(range(n))
        for i in range(n - 1, 0, -1):
            j = self.below(i + 1)
            perm[i], perm[j] = perm[j], perm[i]
        return torch.tensor(perm, dtype=torch.int64)


class FastNoise(dt.FastNoise):
    """For timing only: torch's own draws (the Python stream would dominate the measured time)."""

    def offsets(self, count, bound):
        return torch.randint(0, bound, (count,)) if bound > 0 else torch.zeros(count, dtype=torch.int64)

    def permutation(self, n):
        return torch.randperm(n)


def mlp(inp, hidden, out):
    """denoise's nn::MLP with ReLU: Linear layers named 0, 2, 4, ..."""
    return dt.mlp(inp, hidden, out, 'relu')


def q_value(q, features, action):
    return q(torch.cat([features, action], 1)).reshape(features.shape[0])


def grad_norm(params):
    """clip_grad_norm with an infinite bound: the measured norm (the official codes clip nothing)."""
    return torch.nn.utils.clip_grad_norm_(params, math.inf).item()


def polyak(online, target, tau):
    with torch.no_grad():
        t = list(target.parameters())
        torch._foreach_mul_(t, 1.0 - tau)
        torch._foreach_add_(t, list(online.parameters()), alpha=tau)


def crop(stacks, dy, dx, K):
    """Crops [N, C, K, K] (float, 0..255) of uint8 stacks [N, C, S, S], sample n at (dy[n], dx[n])."""
    N, C, S, _ = stacks.shape
    if K == S:
        return stacks.float()
    r = torch.arange(K)
    ys = (dy[:, None] + r)[:, None, :, None]
    xs = (dx[:, None] + r)[:, None, None, :]
    return stacks[torch.arange(N)[:, None, None, None], torch.arange(C)[None, :, None, None], ys, xs].float()


# ---- the pixel SAC core (lib/agent/pixel_sac.cpp) ----

class ConvTrunk(nn.ModuleList):
    """PixelConvTrunk: convs named 0, 1, ...; ReLU each; flattened."""

    def __init__(self, channels, filters, layers):
        super().__init__([nn.Conv2d(channels if l == 0 else filters, filters, 3, 2 if l == 0 else 1) for l in range(layers)])

    def forward(self, pixels):
        x = pixels * (1.0 / 255.0)
        for conv in self:
            x = F.relu(conv(x))
        return x.flatten(1)


class FeatureHead(nn.Module):
    """PixelFeatureHead: Linear and LayerNorm (eps 1e-5), no tanh."""

    def __init__(self, inp, features):
        super().__init__()
        self.fc = nn.Linear(inp, features)
        self.ln = nn.LayerNorm(features, eps=1e-5)

    def forward(self, x):
        return self.ln(self.fc(x))


class ClippedActor(nn.Module):
    """SacPolicyHead, tanh_normal_clipped_log_std: mean and log std squashed into [lo, hi]; std = exp."""

    def __init__(self, features, action_dim, hidden, log_std_min=-10.0, log_std_max=2.0):
        super().__init__()
        self.net = mlp(features, [hidden, hidden], 2 * action_dim)
        self.lo, self.hi = log_std_min, log_std_max

    def forward(self, x):
        m, r = self.net(x).chunk(2, 1)
        return m, torch.exp((torch.tanh(r) + 1.0) * (0.5 * (self.hi - self.lo)) + self.lo)


def out_side(side, layers):
    return (side - 3) // 2 + 1 - 2 * (layers - 1)


def sample(mean, std, rng):
    u = mean + std * rng.standard_normal(mean.shape)
    return u, dt.tanh_normal_log_prob_sum(u, mean, std), torch.tanh(u)


class PixelSac:
    """The core's networks and Adams under denoise's checkpoint names (policy.<kind>.<group>.<name>)."""

    def __init__(self, c, action_dim, kind):
        self.c, self.kind, self.A = c, kind, action_dim
        self.S, self.K, frames = c['env.image_size'], c['policy.pixel.crop_size'], c['policy.pixel.frames']
        self.C = 3 * frames
        Fd, n, layers, h = (c['policy.pixel.feature_dim'], c['policy.pixel.conv_filters'], c['policy.pixel.conv_layers'],
                            c['policy.pixel.hidden'])
        flat = n * out_side(self.K, layers) ** 2
        self.encoder, self.encoder_target = ConvTrunk(self.C, n, layers), ConvTrunk(self.C, n, layers)
        self.critic_head, self.critic_head_target = FeatureHead(flat, Fd), FeatureHead(flat, Fd)
        self.actor_head = FeatureHead(flat, Fd)
        self.actor = ClippedActor(Fd, action_dim, h)
        self.q1, self.q2, self.q1_target, self.q2_target = (mlp(Fd + action_dim, [h, h], 1) for _ in range(4))
        for m in (self.encoder_target, self.critic_head_target, self.q1_target, self.q2_target):
            m.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))
        self.discount = c['policy.discount']
        self.tau_q, self.tau_encoder = c['policy.pixel.tau_q'], c['policy.pixel.tau_encoder']
        self.interval = c['policy.pixel.update_interval']
        self.target_entropy = -float(action_dim)
        self.eps = 1e-8  # PixelSacConfig::adam_eps (no config key)
        critic_lr = c['policy.pixel.critic_lr']
        self.encoder_params = list(self.encoder.parameters()) + list(self.critic_head.parameters())
        self.q_params = list(self.q1.parameters()) + list(self.q2.parameters())
        self.actor_params = list(self.actor_head.parameters()) + list(self.actor.parameters())
        self.critic_opt = self.adam(self.q_params + self.encoder_params, critic_lr)
        self.actor_opt = self.adam(self.actor_params, c['policy.pixel.actor_lr'])
        self.alpha_opt = self.adam([self.log_alpha], c['policy.pixel.alpha_lr'], beta1=0.5)
        self.steps = 0

    def adam(self, params, lr, beta1=0.9, weight_decay=0.0):
        return torch.optim.Adam(params, lr=lr, betas=(beta1, 0.999), eps=self.eps, weight_decay=weight_decay)

    def groups(self):
        return [('encoder', self.encoder), ('critic_head', self.critic_head), ('actor_head', self.actor_head),
                ('actor', self.actor), ('q1', self.q1), ('q2', self.q2), ('encoder_target', self.encoder_target),
                ('critic_head_target', self.critic_head_target), ('q1_target', self.q1_target),
                ('q2_target', self.q2_target), ('log_alpha', self.log_alpha)] + self.extra_groups()

    def named_parameters(self):
        for group, m in self.groups():
            if isinstance(m, nn.Parameter):
                yield f'policy.{self.kind}.{group}.value', m
            else:
                for name, p in m.named_parameters():
                    yield f'policy.{self.kind}.{group}.{name}', p

    def optimizers(self):
        return [self.critic_opt, self.actor_opt, self.alpha_opt] + self.extra_optimizers()

    def alpha(self):
        return float(torch.tensor(math.exp(float(self.log_alpha.item())), dtype=torch.float32))

    def crop_batch(self, pixels, count, rng):
        """PixelSac::crop_batch: 2 (count + 1) B offsets in [0, S - K) (dy, dx per crop), crops 0 .. count - 1
        of row 0, crop `count` of row 1."""
        B = pixels.shape[1]
        off = rng.offsets(2 * (count + 1) * B, self.S - self.K).reshape(count + 1, 2, B)
        return [crop(pixels[1 if k == count else 0], off[k, 0], off[k, 1], self.K) for k in range(count + 1)]

    def target_features(self, x):
        return self.critic_head_target(self.encoder_target(x))

    def critic_step(self, obs, next_obs, action, reward, alpha, rng, m):
        with torch.no_grad():
            mean, std = self.actor(self.actor_head(self.encoder(next_obs)))
            _, log_pi, a = sample(mean, std, rng)
            f = self.target_features(next_obs)
            q_next = torch.min(q_value(self.q1_target, f, a), q_value(self.q2_target, f, a)) - log_pi * alpha
            target = reward + q_next * self.discount
        f = self.critic_head(self.encoder(obs))
        q1, q2 = q_value(self.q1, f, action), q_value(self.q2, f, action)
        loss = ((q1 - target) ** 2).mean() + ((q2 - target) ** 2).mean()
        self.critic_opt.zero_grad()
        loss.backward()
        m['grad_norm/critic'] = grad_norm(self.q_params + self.encoder_params)
        self.critic_opt.step()
        m['policy/q_loss'] = loss.item()
        m['policy/q_mean'] = 0.5 * (q1.double().mean().item() + q2.double().mean().item())
        m['policy/target_mean'] = target.double().mean().item()

    def actor_step(self, due, obs, alpha, rng, m):
        if not due:
            for name in ('policy/actor_loss', 'policy/alpha_loss', 'policy/log_prob', 'grad_norm/actor'):
                m[name] = 0.0
            return
        with torch.no_grad():
            conv = self.encoder(obs)
            f = self.critic_head(conv)
        mean, std = self.actor(self.actor_head(conv))
        _, log_pi, a = sample(mean, std, rng)
        loss = (log_pi * alpha - torch.min(q_value(self.q1, f, a), q_value(self.q2, f, a))).mean()
        for p, g in zip(self.actor_params, torch.autograd.grad(loss, self.actor_params)):  # the Q nets frozen
            p.grad = g
        m['grad_norm/actor'] = grad_norm(self.actor_params)
        self.actor_opt.step()
        alpha_loss = (torch.exp(self.log_alpha) * (-log_pi - self.target_entropy).detach()).mean()
        self.alpha_opt.zero_grad()
        alpha_loss.backward()
        self.alpha_opt.step()
        m['policy/actor_loss'] = loss.item()
        m['policy/alpha_loss'] = alpha_loss.item()
        m['policy/log_prob'] = log_pi.detach().double().mean().item()

    # What follows an Adam step of the encoder (chained). Adam's first step, lr g / (|g| + eps), amplifies
    # float-level differences at the elements whose gradient is near eps, and the ReLU gates pass the moved
    # weights on: on the quick DBC case (64 windows) 17 elements of the encoder with |g| at 1e-8 .. 1e-7 of
    # their tensor's largest differ from a float64 run of this reference by up to 4e-5 after the critic step,
    # and its later gradients then differ from ours by up to 2% (the actor's first layer); continued from
    # our encoder after the critic step, the float64 run agrees with every later gradient of ours to 4e-6
    # (CURL's contrastive step alike: 3e-6). So the method's own step on the encoder (after the critic's) and
    # an actor step after an encoder step are compared loosely, CHAINED_RTOL for their losses and norms and
    # CHAINED_GRADS for their gradients; a case with the learning rates 0 (policy.pixel.critic_lr, and for
    # DBC's actor policy.dbc.encoder_lr) compares them as tightly as the rest.
    def chained(self):
        """The metric names and the parameter-name parts whose values follow an Adam step of the encoder."""
        return set(), ()

    def gradient_tolerance(self, name, tol):
        return max(tol, CHAINED_GRADS) if any(part in name for part in self.chained()[1]) else tol

    def metric_tolerance(self, key, rtol):
        return max(rtol, CHAINED_RTOL) if key in self.chained()[0] else rtol

    def update_targets(self):
        polyak(self.q1, self.q1_target, self.tau_q)
        polyak(self.q2, self.q2_target, self.tau_q)
        polyak(self.encoder, self.encoder_target, self.tau_encoder)
        polyak(self.critic_head, self.critic_head_target, self.tau_encoder)


class Curl(PixelSac):
    def __init__(self, c, action_dim):
        super().__init__(c, action_dim, 'curl')
        Fd = c['policy.pixel.feature_dim']
        self.w = nn.Parameter(torch.zeros(Fd, Fd))
        lr = c['policy.curl.encoder_lr']
        self.double_step = c['policy.curl.double_step']
        self.encoder_opt = self.adam(self.encoder_params, lr)
        self.curl_encoder_opt = self.adam(self.encoder_params, lr)
        self.w_opt = self.adam([self.w], lr)

    def extra_groups(self):
        return [('bilinear', self.w)]

    def chained(self):
        if self.c['policy.pixel.critic_lr'] == 0:
            return set(), ()
        return ({'policy/curl_loss', 'policy/curl_accuracy', 'policy/actor_loss', 'policy/alpha_loss', 'policy/log_prob',
                 'grad_norm/actor'}, ('.encoder.', '.critic_head.', '.actor_head.', '.actor.', '.log_alpha.', '.bilinear.'))

    def extra_optimizers(self):
        return [self.encoder_opt, self.curl_encoder_opt, self.w_opt]

    def update(self, pixels, actions, rewards, rng):
        B, A, k = pixels.shape[1], self.A, self.steps
        anchor, positive, next_obs = self.crop_batch(pixels, 2, rng)
        alpha = self.alpha()
        m = {}
        self.critic_step(anchor, next_obs, actions[1], rewards[1], alpha, rng, m)
        self.actor_step(k % self.interval == 0, anchor, alpha, rng, m)
        m['policy/alpha'] = alpha
        if k % self.interval == 0:
            self.update_targets()
        # The bilinear InfoNCE: anchors through the critic encoder, positives through the target encoder.
        anchors = self.critic_head(self.encoder(anchor))
        with torch.no_grad():
            keys = self.target_features(positive)
        logits = (anchors @ self.w) @ keys.t()
        loss = F.cross_entropy(logits, torch.arange(B))
        self.encoder_opt.zero_grad()
        self.w_opt.zero_grad()
        loss.backward()
        self.encoder_opt.step()
        if self.double_step:
            self.curl_encoder_opt.step()  # the same gradients, its own moments
        self.w_opt.step()
        with torch.no_grad():
            hits = ((anchors @ self.w) @ keys.t()).argmax(1).eq(torch.arange(B)).sum().item()
        m['policy/curl_loss'] = loss.item()
        m['policy/curl_accuracy'] = hits / B
        self.steps += 1
        return m


def huber(x):
    c = x.clamp(-1.0, 1.0)
    return c * c * 0.5 + (x - c) * c


class Transition(nn.Module):
    def __init__(self, features, action_dim, hidden):
        super().__init__()
        self.fc, self.ln = nn.Linear(features + action_dim, hidden), nn.LayerNorm(hidden, eps=1e-5)
        self.fc_mu, self.fc_sigma = nn.Linear(hidden, features), nn.Linear(hidden, features)

    def forward(self, x):
        h = F.relu(self.ln(self.fc(x)))
        return self.fc_mu(h), torch.sigmoid(self.fc_sigma(h)) * (10.0 - 1e-4) + 1e-4


class RewardDecoder(nn.Module):
    def __init__(self, features, hidden):
        super().__init__()
        self.fc, self.ln, self.out = nn.Linear(features, hidden), nn.LayerNorm(hidden, eps=1e-5), nn.Linear(hidden, 1)

    def forward(self, z):
        return self.out(F.relu(self.ln(self.fc(z))))


class Dbc(PixelSac):
    def __init__(self, c, action_dim):
        super().__init__(c, action_dim, 'dbc')
        Fd, h = c['policy.pixel.feature_dim'], c['policy.dbc.transition_hidden']
        self.transition, self.reward_decoder = Transition(Fd, action_dim, h), RewardDecoder(Fd, h)
        self.bisim_coef = c['policy.dbc.bisim_coef']
        self.encoder_opt = self.adam(self.encoder_params, c['policy.dbc.encoder_lr'])
        wd = c['policy.dbc.decoder_weight_decay']
        self.decoder_opt = self.adam(list(self.transition.parameters()) + list(self.reward_decoder.parameters()),
                                     c['policy.dbc.decoder_lr'], weight_decay=wd)

    def extra_groups(self):
        return [('transition', self.transition), ('reward_decoder', self.reward_decoder)]

    def chained(self):
        actor = ({'policy/actor_loss', 'policy/alpha_loss', 'policy/log_prob', 'grad_norm/actor'},
                 ('.actor_head.', '.actor.', '.log_alpha.'))
        model = ({'policy/transition_loss', 'policy/reward_loss', 'policy/bisim_loss'},
                 ('.encoder.', '.critic_head.', '.transition.', '.reward_decoder.'))
        if self.c['policy.pixel.critic_lr'] > 0:
            return actor[0] | model[0], actor[1] + model[1]
        return actor if self.c['policy.dbc.encoder_lr'] > 0 else (set(), ())

    def extra_optimizers(self):
        return [self.encoder_opt, self.decoder_opt]

    def update(self, pixels, actions, rewards, rng):
        k = self.steps
        obs, next_obs = self.crop_batch(pixels, 1, rng)
        action, reward = actions[1], rewards[1]
        alpha = self.alpha()
        m = {}
        self.critic_step(obs, next_obs, action, reward, alpha, rng, m)
        # Transition, reward and bisimulation losses through the updated encoder, one backward.
        h = self.critic_head(self.encoder(obs))
        with torch.no_grad():
            next_h = self.critic_head(self.encoder(next_obs))
        mu, sigma = self.transition(torch.cat([h, action], 1))
        transition_loss = (((mu - next_h) / sigma) ** 2 * 0.5 + torch.log(sigma)).mean()
        z = mu + sigma * rng.standard_normal(mu.shape)
        reward_loss = ((self.reward_decoder(z) - reward.reshape(-1, 1)) ** 2).mean()
        perm = rng.permutation(h.shape[0])
        with torch.no_grad():  # the target distance in double from the float values, as ours
            md, sd, rd = mu.double(), sigma.double(), reward.double()
            dr = (rd - rd[perm]).abs()
            r_dist = torch.where(dr < 1, 0.5 * dr * dr, dr - 0.5)
            target = (r_dist[:, None] + self.discount * torch.sqrt((md - md[perm]) ** 2 + (sd - sd[perm]) ** 2)).float()
        bisim = ((huber(h - h[perm]) - target) ** 2).mean()
        loss = bisim * self.bisim_coef + transition_loss + reward_loss
        self.encoder_opt.zero_grad()
        self.decoder_opt.zero_grad()
        loss.backward()
        self.encoder_opt.step()
        self.decoder_opt.step()
        m['policy/transition_loss'] = transition_loss.item()
        m['policy/reward_loss'] = reward_loss.item()
        m['policy/bisim_loss'] = bisim.item()
        self.actor_step(k % self.interval == 0, obs, alpha, rng, m)
        m['policy/alpha'] = alpha
        if k % self.interval == 0:
            self.update_targets()
        self.steps += 1
        return m


# ---- PI-SAC (lib/agent/pisac.cpp) ----

class FilterResponseNorm(nn.Module):
    def __init__(self, channels, eps=1e-6):
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(channels))
        self.beta = nn.Parameter(torch.zeros(channels))
        self.tau = nn.Parameter(torch.zeros(channels))
        self.eps = eps

    def forward(self, x):
        nu2 = (x * x).mean((2, 3), keepdim=True)
        y = x * torch.rsqrt(nu2 + self.eps) * self.gamma.view(1, -1, 1, 1) + self.beta.view(1, -1, 1, 1)
        return torch.maximum(y, self.tau.view(1, -1, 1, 1))


class FrnEncoder(nn.Module):
    def __init__(self, c):
        super().__init__()
        n, layers, frames = c['policy.pixel.conv_filters'], c['policy.pixel.conv_layers'], c['policy.pixel.frames']
        self.layers = layers
        for l in range(layers):
            setattr(self, f'conv{l}', nn.Conv2d(3 * frames if l == 0 else n, n, 3, 2 if l == 0 else 1))
            setattr(self, f'frn{l}', FilterResponseNorm(n))
        self.fc = nn.Linear(n * out_side(c['env.image_size'], layers) ** 2, c['policy.pixel.feature_dim'])
        self.ln = nn.LayerNorm(c['policy.pixel.feature_dim'], eps=1e-5)

    def forward(self, pixels):
        x = pixels * (1.0 / 255.0)
        for l in range(self.layers):
            x = getattr(self, f'frn{l}')(getattr(self, f'conv{l}')(x))
        return self.ln(self.fc(x.flatten(1)))


class BatchNormTrain(nn.Module):
    def __init__(self, features, eps=1e-3):
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(features))
        self.beta = nn.Parameter(torch.zeros(features))
        self.eps = eps

    def forward(self, x):
        centred = x - x.mean(0, keepdim=True)
        var = (centred * centred).mean(0, keepdim=True)
        return centred * torch.rsqrt(var + self.eps) * self.gamma + self.beta


class CebHead(nn.Module):
    def __init__(self, inp, c):
        super().__init__()
        self.features = c['policy.pixel.feature_dim']
        self.net = mlp(inp, [128, 128], 2 * self.features)
        self.bn = BatchNormTrain(2 * self.features)

    def loc(self, x):
        return self.bn(self.net(x))[:, :self.features]


def ceb_loss(z, loc_e, loc_b, loc_b1, beta, smoothing):
    half_sq = lambda a, b: ((a - b) ** 2).sum(1) * 0.5
    log_e = -half_sq(z, loc_e)
    i_c = half_sq(z, loc_b) + log_e
    i_c1 = half_sq(z, loc_b1) + log_e
    logits = ((z * z).sum(1, keepdim=True) + (loc_b * loc_b).sum(1)[None, :] - (z @ loc_b.t()) * 2.0) * -0.5
    i_yz = torch.diagonal(logits) - torch.logsumexp(logits, 1) + math.log(z.shape[0])
    return (i_c * beta - i_yz + i_c1 * (smoothing * beta)).mean()


class Pisac:
    def __init__(self, c, action_dim):
        self.c, self.kind, self.A = c, 'pisac', action_dim
        Fd, h = c['policy.pixel.feature_dim'], c['policy.pixel.hidden']
        self.encoder, self.encoder_target, self.encoder_backward = FrnEncoder(c), FrnEncoder(c), FrnEncoder(c)
        self.forward_head, self.backward_head = CebHead(Fd + 3 * action_dim, c), CebHead(Fd + 3, c)
        self.actor = mlp(Fd, [h, h], 2 * action_dim)
        self.q1, self.q2, self.q1_target, self.q2_target = (mlp(Fd + action_dim, [h, h], 1) for _ in range(4))
        for m in (self.encoder_target, self.encoder_backward, self.q1_target, self.q2_target):
            m.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))
        self.discount, self.tau, self.tau_backward = c['policy.discount'], 0.005, 0.05
        self.beta, self.smoothing = c['policy.pisac.beta'], 0.6
        self.initial_feature_steps = c['policy.pisac.initial_feature_steps']
        self.target_entropy = -0.5 * action_dim
        lr = c['policy.pisac.lr']
        adam = lambda params: torch.optim.Adam(params, lr=lr, eps=1e-8)
        self.q_params = list(self.q1.parameters()) + list(self.q2.parameters())
        self.critic_opt = adam(self.q_params + list(self.encoder.parameters()))
        self.actor_opt = adam(self.actor.parameters())
        self.alpha_opt = adam([self.log_alpha])
        self.ceb_params = [list(self.encoder.parameters()), list(self.forward_head.parameters()),
                           list(self.backward_head.parameters())]
        self.ceb_opt = adam(sum(self.ceb_params, []))
        self.steps = 0

    def groups(self):
        return [('encoder', self.encoder), ('encoder_target', self.encoder_target),
                ('encoder_backward', self.encoder_backward), ('forward_head', self.forward_head),
                ('backward_head', self.backward_head), ('actor', self.actor), ('q1', self.q1), ('q2', self.q2),
                ('q1_target', self.q1_target), ('q2_target', self.q2_target), ('log_alpha', self.log_alpha)]

    named_parameters = PixelSac.named_parameters
    # The biases of the heads' last Dense, whose outputs the BatchNorm centres: their gradient is zero in exact
    # arithmetic, so both sides hold float noise there and Adam's first step (lr g / (|g| + eps)) moves them
    # by +-lr at random. The check asks both gradients to be at noise level against the layer's weights'.
    zero_gradient_biases = ('policy.pisac.forward_head.net.4.bias', 'policy.pisac.backward_head.net.4.bias')

    def optimizers(self):
        return [self.critic_opt, self.actor_opt, self.alpha_opt, self.ceb_opt]

    def policy(self, features):
        mean, raw = self.actor(features).chunk(2, 1)
        return mean, torch.exp(raw)

    def update(self, pixels, actions, rewards, rng):
        B, A = pixels.shape[1], self.A
        frames = lambda row: pixels[row].float()
        alpha = float(torch.tensor(math.exp(float(self.log_alpha.item())), dtype=torch.float32))
        m = {'policy/q_loss': 0.0, 'policy/actor_loss': 0.0, 'policy/alpha_loss': 0.0, 'policy/alpha': alpha,
             'grad_norm/critic': 0.0, 'grad_norm/actor': 0.0}
        if self.steps >= self.initial_feature_steps:
            x0, x1 = frames(0), frames(1)
            action, reward = actions[1], rewards[1]
            f0 = self.encoder(x0)
            f0_before = f0.detach()  # the actor's input: features from before the critic step
            with torch.no_grad():
                mean, std = self.policy(self.encoder(x1))
                _, log_pi, a = sample(mean, std, rng)
                f = self.encoder_target(x1)
                target = reward + (torch.min(q_value(self.q1_target, f, a), q_value(self.q2_target, f, a)) -
                                   log_pi * alpha) * self.discount
            loss = (((q_value(self.q1, f0, action) - target) ** 2).mean() +
                    ((q_value(self.q2, f0, action) - target) ** 2).mean()) * 0.5
            self.critic_opt.zero_grad()
            loss.backward()
            m['grad_norm/critic'] = grad_norm(self.q_params + list(self.encoder.parameters()))
            self.critic_opt.step()
            m['policy/q_loss'] = loss.item()
            mean, std = self.policy(f0_before)
            _, log_pi, a = sample(mean, std, rng)
            a_loss = (log_pi * alpha - torch.min(q_value(self.q1, f0_before, a), q_value(self.q2, f0_before, a))).mean()
            params = list(self.actor.parameters())
            for p, g in zip(params, torch.autograd.grad(a_loss, params)):  # the Q nets frozen
                p.grad = g
            m['grad_norm/actor'] = grad_norm(params)
            self.actor_opt.step()
            m['policy/actor_loss'] = a_loss.item()
            t_loss = (self.log_alpha * (-log_pi - self.target_entropy).detach()).mean()
            self.alpha_opt.zero_grad()
            t_loss.backward()
            self.alpha_opt.step()
            m['policy/alpha_loss'] = t_loss.item()
            polyak(self.q1, self.q1_target, self.tau)
            polyak(self.q2, self.q2_target, self.tau)
            polyak(self.encoder, self.encoder_target, self.tau)
        # CEB: the forward encoder sees a0 a1 a2 (rows 1 .. 3), the backward one r1 r2 r3 and r2 r3 r4.
        a0 = actions[1:4].permute(1, 0, 2).reshape(B, 3 * A)
        r0, r1 = rewards[1:4].t(), rewards[2:5].t()
        loc_e = self.forward_head.loc(torch.cat([self.encoder(frames(0)), a0], 1))
        z = loc_e + rng.standard_normal(loc_e.shape)
        with torch.no_grad():
            b0, b1 = self.encoder_backward(frames(3)), self.encoder_backward(frames(4))
        loc_b = self.backward_head.loc(torch.cat([b0, r0], 1))
        loc_b1 = self.backward_head.loc(torch.cat([b1, r1], 1))
        loss = ceb_loss(z, loc_e, loc_b, loc_b1, self.beta, self.smoothing)
        self.ceb_opt.zero_grad()
        loss.backward()
        m['grad_norm/ceb'] = grad_norm(sum(self.ceb_params, []))
        self.ceb_opt.step()
        polyak(self.encoder, self.encoder_backward, self.tau_backward)
        m['policy/ceb_loss'] = loss.item()
        self.steps += 1
        return m


LEARNERS = {'curl_update': Curl, 'dbc_update': Dbc, 'pisac_update': Pisac}
CHAINED_RTOL, CHAINED_GRADS = 5e-3, 5e-2  # PixelSac.chained


class SmallGradients:
    """Marks the parameter elements whose gradient at some Adam step was small: |g| <= tol times its tensor's
    largest (exact zeros included). Adam's first step moves an element by lr g / (|g| + eps), about lr sign(g):
    two correct float32 implementations whose gradients agree to `tol` of the tensor's largest can step such
    an element in opposite directions (2 lr apart, more over several Adams). The pixel updates chain several
    Adam steps on ReLU / TLU encoders (CURL: the critic's, then the contrastive one's twice): the first step's
    float-level differences move the ReLU gates the second one sees, so its gradients agree only to about
    1e-3 of their largest at the quick sizes (each step alone, on the same inputs, agrees with a float64 run
    to ~3e-6). The check allows those elements to differ, counts them, and compares every other element."""

    def __init__(self, optimizers, tol):
        self.masks, self.tol = {}, tol  # tol: a parameter -> its tolerance
        for opt in optimizers:
            step = opt.step

            def recorded(*a, _step=step, _opt=opt, **k):
                for group in _opt.param_groups:
                    for p in group['params']:
                        if p.grad is not None:
                            g = p.grad.abs()
                            small = g <= self.tol(p) * g.max()
                            self.masks[p] = self.masks[p] | small if p in self.masks else small
                return _step(*a, **k)
            opt.step = recorded

    def compare(self, learner, tensors, atol):
        """The largest |ours - theirs| over the elements without a small gradient, where, and how many elements
        with one differ by more than atol, of how many."""
        worst, where, excused, total = 0.0, '', 0, 0
        for name, p in learner.named_parameters():
            d = (p.detach() - tensors['after.' + name]).abs()
            total += d.numel()
            mask = self.masks.get(p)
            if mask is not None:
                excused += int(((d > atol) & mask).sum().item())
                d = d.masked_fill(mask, 0.0)
            m = d.max().item()
            if m > worst:
                worst, where = m, name
        return worst, where, excused, total


def load(learner, tensors, prefix):
    dt.Learner.load(learner, tensors, prefix)


def load_case(path, with_after=True):
    keep = lambda name: with_after or not (name.startswith('after.') or name.startswith('grad.'))
    tensors, meta = dt.load_safetensors(path, keep)
    if meta.get('case') not in CASES:
        raise SystemExit(f'{path} is not a pixel-baseline case (metadata "case" is {meta.get("case")!r})')
    config = dt.flatten(tomllib.loads(meta['config']))
    learner = LEARNERS[meta['case']](config, int(meta['action_dim']))
    load(learner, tensors, 'before.')
    batch = (tensors['batch.pixels'].clone(), tensors['batch.actions'].clone(), tensors['batch.rewards'].clone())
    return learner, tensors, meta, batch


def check(args):
    torch.set_num_threads(args.threads)
    learner, tensors, meta, (pixels, actions, rewards) = load_case(args.case)
    params = dict(learner.named_parameters())
    tolerance = lambda name: getattr(learner, 'gradient_tolerance', lambda n, t: t)(name, args.rtol_grads)
    tolerances = {p: tolerance(name) for name, p in params.items()}
    small = SmallGradients(learner.optimizers(), lambda p: tolerances[p])
    terms = learner.update(pixels, actions, rewards, Rng(int(meta['noise_seed'])))
    failures = []

    def compare(name, ours, theirs, rtol, atol=1e-6):
        ok = abs(ours - theirs) <= atol + rtol * abs(ours)
        print(f'{"ok  " if ok else "FAIL"} {name:44s} denoise {ours:.9g}  torch {theirs:.9g}')
        if not ok:
            failures.append(name)

    L, B = actions.shape[0], actions.shape[1]
    print(f'== {meta["case"]}: {B} windows of {L} stacks {tuple(pixels.shape[2:])}, actions {actions.shape[2]}')
    recorded = sorted(k[len('pixel.'):] for k in meta if k.startswith('pixel.'))
    missing = sorted(set(recorded) ^ set(terms))
    if missing:
        print(f'FAIL metrics only on one side: {missing}')
        failures.append('metric names')
    for key in recorded:
        if key in terms:
            rtol = getattr(learner, 'metric_tolerance', lambda k, t: t)(key, args.rtol)
            compare('pixel.' + key + (' (chained)' if rtol != args.rtol else ''), float(meta['pixel.' + key]), terms[key],
                    rtol)
    # Gradients that are zero in exact arithmetic (Pisac.zero_gradient_biases): at float-noise level on both
    # sides against their layer's weights', and their elements left out of the parameter comparison below.
    for name in getattr(learner, 'zero_gradient_biases', ()):
        weight = tensors['grad.' + name[:-len('bias')] + 'weight'].abs().max().item()
        level = max(tensors['grad.' + name].abs().max().item(), params[name].grad.abs().max().item()) / weight
        compare(f'{name[len("policy."):]} gradient / weights\'', 0.0, level, 0.0, atol=1e-5)
        small.masks[params[name]] = torch.ones_like(params[name], dtype=torch.bool)
    # The gradient each parameter holds after the update (that of its last step), per tensor relative to its
    # largest element, to its tensor's tolerance (gradient_tolerance); the targets have none.
    worst, where = {}, {}
    for name, p in learner.named_parameters():
        if p.grad is None or name in getattr(learner, 'zero_gradient_biases', ()):
            continue
        ours = tensors['grad.' + name]
        d = ((p.grad - ours).abs().max() / (ours.abs().max() + 1e-12)).item()
        tol = tolerances[p]
        if d >= worst.get(tol, -1.0):
            worst[tol], where[tol] = d, name
    for tol in sorted(worst):
        compare(f'last-step gradients (max rel diff, {where[tol]})', 0.0, worst[tol], 0.0, atol=tol)
    # Parameters after the update: every Adam step and the Polyak targets; but for the elements whose gradient
    # was within the gradients' tolerance of zero at one of their Adam steps (SmallGradients), of which at most
    # 0.1% may differ by more than the tolerance.
    worst, where, excused, total = small.compare(learner, tensors, args.atol_params)
    compare(f'after-update params (max abs diff, {where})', 0.0, worst, 0.0, atol=args.atol_params)
    compare(f'elements off with a small gradient ({excused} of {total})', 0.0, excused / total, 0.0, atol=1e-3)
    if failures:
        print(f'pixel_torch check: {len(failures)} mismatches: {", ".join(failures)}')
        return 1
    print('pixel_torch check: losses, gradient norms and updated parameters agree')
    return 0


def time_update(args):
    torch.set_num_threads(args.threads)
    learner, tensors, meta, batch = load_case(args.case, with_after=False)
    del tensors  # the case's buffer: the networks and the batch are copies
    noise = FastNoise()
    run = lambda: learner.update(*batch, noise)
    run()  # two warm-ups, as ours (lib/nn/bench.cpp time_runs)
    run()
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print('RESULT ' + json.dumps({'mode': 'pixel', 'case': meta['case'], 'threads': args.threads,
                                  'repeats': args.repeats, 'median_s': statistics.median(times), 'min_s': min(times),
                                  'peak_rss_mib': peak, 'torch': torch.__version__}))
    return 0


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest='command', required=True)
    c = sub.add_parser('check', help='compare with the losses recorded in the case')
    c.add_argument('case')
    c.add_argument('--rtol', type=float, default=2e-4, help='relative tolerance of losses and norms')
    c.add_argument('--rtol-grads', type=float, default=3e-3,
                   help="tolerance of each parameter's last-step gradient, relative to its tensor's largest element")
    c.add_argument('--atol-params', type=float, default=1e-4, help='absolute tolerance of parameters (as denoise_torch.py)')
    c.add_argument('--threads', type=int, default=1)
    t = sub.add_parser('time', help='time successive updates on the case')
    t.add_argument('case')
    t.add_argument('--mode', choices=['pixel'], default='pixel', help='the only mode (the CLI passes it)')
    t.add_argument('--threads', type=int, default=2)
    t.add_argument('--repeats', type=int, default=3)
    args = p.parse_args()
    return check(args) if args.command == 'check' else time_update(args)


if __name__ == '__main__':
    sys.exit(main())
