#!/usr/bin/python3
"""PyTorch reference of denoise's SAC updates: the latent SAC and the state SAC (lib/agent/sac.h).

The yardstick of `denoise bench train --torch --rows latent_sac_update,state_sac_update`, never a dependency
of the product. Written from denoise's own definitions (lib/agent/sac.cpp, latent_sac.cpp), step for step
and in the same order of random draws, so that on the same case it computes the same losses:

  sac_torch.py check CASE [--rtol R]     compare our losses, gradient norms and updated parameters with the
                                          ones recorded in CASE; exit 1 on a mismatch
  sac_torch.py time CASE --threads T --repeats R
                                          time successive updates (median of R after two warm-ups) and
                                          print one line 'RESULT {"median_s": ..., "peak_rss_mib": ...}'

CASE is written by dn_bench_train_write_case with one SAC row's bit (`denoise bench train --rows
latent_sac_update --write-case FILE`): the networks before ("before.*") and after ("after.*") one SAC update,
its batch ("sac.signal" [L * B, F] time-major, "batch.actions" [L, B, A], "batch.rewards" [L, B]) and as
metadata the resolved config, the row ("case"), the noise stream's seed and our SacTerms ("sac.*").

The update, as SacConfig selects it from the config (agent/sac.h; train/config.cpp policy_config):
  transitions  rows t = 0 .. L-2 of every chunk: s_t, a_t (actions row t + 1), s_{t+1}; reward r_x(s_{t+1})
               of the world model's signal reward head (latent SAC, no gradient) or the env's r_{t+1}
  actor        policy.sac.actor: scaled (mean s tanh(m / s), std softplus(raw + log(e^init_std - 1)) +
               min_std) or clipped_log_std (mean m, log std in [-5, 2] through tanh); hidden layers
               policy.actor_layers x policy.hidden, activation policy.sac.activation (elu / relu)
  Q nets       two, [s, a] -> policy.sac.q_layers x policy.sac.q_hidden -> 1, with targets
  target       y = r + discount (min(Q1', Q2')(s', a') - alpha log p), a' ~ pi(.|s'); log p of the
               current-state sample under pi(.|s') when policy.sac.official_target_logprob (the official
               code's quirk), else of a'
  losses       Q: 0.5 MSE each (q_loss = half) or the sum (sum); actor: mean(alpha log pi - min Q) through
               the updated Q nets; alpha: -mean(log_alpha (log pi + H)) (log_alpha) or
               mean(alpha (-log pi - H)) (alpha), H = -A
  steps        Adam (lr policy.sac.lr, eps model.adam_eps) on Q (one over both nets), actor and log alpha, each
               clipped to policy.sac.grad_clip (0: none); Polyak tau every policy.sac.target_update_interval
               updates (the first update is update 0, which steps)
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
import denoise_torch as dt  # noqa: E402  (Rng, safetensors, WorldModel, tanh_normal_log_prob_sum)


mlp = dt.mlp  # denoise's nn::MLP


class Actor(nn.Module):
    """SacPolicyHead: the pre-tanh Gaussian of a tanh-Normal policy."""

    def __init__(self, c, feature, action_dim):
        super().__init__()
        self.net = mlp(feature, [c['policy.hidden']] * c['policy.actor_layers'], 2 * action_dim,
                       c['policy.sac.activation'])
        self.scaled = c['policy.sac.actor'] == 'scaled'
        self.mean_scale = c['policy.mean_scale']
        self.raw_init_std = math.log(math.expm1(c['policy.init_std']))
        self.min_std = c['policy.min_std']
        self.log_std_min, self.log_std_max = -5.0, 2.0  # SacConfig's defaults (no config keys)

    def forward(self, x):
        m, r = self.net(x).chunk(2, 1)
        if self.scaled:
            return torch.tanh(m * (1.0 / self.mean_scale)) * self.mean_scale, \
                F.softplus(r + self.raw_init_std) + self.min_std
        log_std = (torch.tanh(r) + 1.0) * (0.5 * (self.log_std_max - self.log_std_min)) + self.log_std_min
        return m, torch.exp(log_std)


def q_value(q, obs, action):
    return q(torch.cat([obs, action], 1)).reshape(obs.shape[0])


def clip_or_measure(params, max_norm):
    return torch.nn.utils.clip_grad_norm_(params, max_norm if max_norm > 0 else math.inf).item()


class SacLearner:
    """The SAC learner of a case: actor, twin Q nets and their targets, log alpha, three Adams; for latent SAC
    also the world model whose r_x gives the rewards (loaded, never trained here)."""

    def __init__(self, c, feature, action_dim, image_size, latent):
        self.c = c
        # The world model whose signal reward head gives the rewards, under its family's checkpoint names.
        self.model, self.model_prefix = None, None
        if latent and c['model.kind'] == 'tia':
            import tia_torch  # noqa: E402  (beside this file, as denoise_torch)
            self.model, self.model_prefix = tia_torch.TiaModel(c, action_dim, image_size), tia_torch.PREFIX
        elif latent:
            self.model, self.model_prefix = dt.WorldModel(c, action_dim, image_size), 'model.rssm.'
        act = c['policy.sac.activation']
        qh, ql = c['policy.sac.q_hidden'], c['policy.sac.q_layers']
        self.actor = Actor(c, feature, action_dim)
        self.q1, self.q2, self.q1_target, self.q2_target = (mlp(feature + action_dim, [qh] * ql, 1, act) for _ in range(4))
        for t in (self.q1_target, self.q2_target):
            t.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(c['policy.sac.init_alpha']), dtype=torch.float32))
        lr, eps = c['policy.sac.lr'], c['model.adam_eps']
        self.q_params = list(self.q1.parameters()) + list(self.q2.parameters())
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=lr, eps=eps)
        self.q_opt = torch.optim.Adam(self.q_params, lr=lr, eps=eps)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=lr, eps=eps)
        self.clip = c['policy.sac.grad_clip']
        self.target_entropy = -float(action_dim)
        self.steps = 0

    def named_parameters(self):
        # denoise's checkpoint names (train/networks.h, Sac::parameter_groups).
        if self.model is not None:
            for name, p in self.model.named_parameters():
                yield self.model_prefix + name, p
        for group, m in (('actor', self.actor), ('q1', self.q1), ('q2', self.q2), ('q1_target', self.q1_target),
                         ('q2_target', self.q2_target)):
            for name, p in m.named_parameters():
                yield f'policy.sac.{group}.{name}', p
        yield 'policy.sac.log_alpha.value', self.log_alpha

    def load(self, tensors, prefix):
        dt.Learner.load(self, tensors, prefix)

    def transitions(self, signal, actions, rewards, L, B):
        """LatentSac::update's transitions: s_t, a_t, r_{t+1}, s_{t+1} for t < L - 1 (time-major rows)."""
        n, A = (L - 1) * B, actions.shape[-1]
        obs, next_obs = signal[:n], signal[B:B + n]
        action = actions.reshape(L * B, A)[B:B + n]
        if self.model is not None:
            with torch.no_grad():
                reward = self.model.reward_x(next_obs).reshape(n)
        else:
            reward = rewards.reshape(L * B)[B:B + n]
        return obs, action, reward, next_obs

    def update(self, obs, action, reward, next_obs, rng):
        c = self.c
        target_step = self.steps % c['policy.sac.target_update_interval'] == 0
        terms = {}
        # 1. The on-policy sample at s; alpha read once as a float constant.
        alpha = float(torch.tensor(math.exp(float(self.log_alpha.item())), dtype=torch.float32))
        terms['alpha'] = alpha
        mean, std = self.actor(obs)
        u = mean + std * rng.standard_normal(mean.shape)
        log_pi = dt.tanh_normal_log_prob_sum(u, mean, std)
        a_pi = torch.tanh(u)
        terms['log_prob'] = log_pi.mean().item()
        # 2. The soft target, without gradients.
        with torch.no_grad():
            nm, ns = self.actor(next_obs)
            u_next = nm + ns * rng.standard_normal(nm.shape)
            lp_next = dt.tanh_normal_log_prob_sum(u if c['policy.sac.official_target_logprob'] else u_next, nm, ns)
            a_next = torch.tanh(u_next)
            q_next = torch.min(q_value(self.q1_target, next_obs, a_next), q_value(self.q2_target, next_obs, a_next))
            target = reward + (q_next - lp_next * alpha) * c['policy.discount']
        terms['target_mean'] = target.mean().item()
        # 3. Q step.
        q1, q2 = q_value(self.q1, obs, action), q_value(self.q2, obs, action)
        mse1, mse2 = ((q1 - target) ** 2).mean(), ((q2 - target) ** 2).mean()
        q_loss = mse1 * 0.5 + mse2 * 0.5 if c['policy.sac.q_loss'] == 'half' else mse1 + mse2
        terms['q_mean'] = 0.5 * (q1.mean().item() + q2.mean().item())
        self.q_opt.zero_grad()
        q_loss.backward()
        terms['q_grad_norm'] = clip_or_measure(self.q_params, self.clip)
        self.q_opt.step()
        terms['q_loss'] = q_loss.item()
        # 4. Actor step through the updated Q nets (only the actor gets gradients).
        q_pi = torch.min(q_value(self.q1, obs, a_pi), q_value(self.q2, obs, a_pi))
        actor_loss = (log_pi * alpha - q_pi).mean()
        params = list(self.actor.parameters())
        for p, g in zip(params, torch.autograd.grad(actor_loss, params)):
            p.grad = g
        terms['actor_grad_norm'] = clip_or_measure(params, self.clip)
        self.actor_opt.step()
        terms['actor_loss'] = actor_loss.item()
        # 5. Temperature step on the same log pi, detached.
        gap = log_pi.detach() + self.target_entropy
        if c['policy.sac.alpha_loss'] == 'log_alpha':
            alpha_loss = -(self.log_alpha * gap).mean()
        else:
            alpha_loss = (torch.exp(self.log_alpha) * -gap).mean()
        self.alpha_opt.zero_grad()
        alpha_loss.backward()
        clip_or_measure([self.log_alpha], self.clip)
        self.alpha_opt.step()
        terms['alpha_loss'] = alpha_loss.item()
        # 6. Polyak.
        if target_step:
            tau = c['policy.sac.tau']
            with torch.no_grad():
                for online, tgt in ((self.q1, self.q1_target), (self.q2, self.q2_target)):
                    t = list(tgt.parameters())
                    torch._foreach_mul_(t, 1.0 - tau)
                    torch._foreach_add_(t, list(online.parameters()), alpha=tau)
        self.steps += 1
        return terms


def load_case(path, with_after=True):
    tensors, meta = dt.load_safetensors(path, lambda name: with_after or not name.startswith('after.'))
    if meta.get('case') not in ('latent_sac_update', 'state_sac_update'):
        raise SystemExit(f'{path} is not a SAC case (metadata "case" is {meta.get("case")!r}); '
                         'denoise_torch.py reads the model and policy cases')
    config = dt.flatten(tomllib.loads(meta['config']))
    signal = tensors['sac.signal']
    latent = meta['case'] == 'latent_sac_update'
    learner = SacLearner(config, signal.shape[1], int(meta['action_dim']), int(meta['image_size']), latent)
    learner.load(tensors, 'before.')
    actions, rewards = tensors['batch.actions'], tensors['batch.rewards']
    L, B = actions.shape[0], actions.shape[1]
    batch = learner.transitions(signal, actions, rewards, L, B)
    return learner, tensors, meta, batch


def check(args):
    torch.set_num_threads(args.threads)
    learner, tensors, meta, (obs, action, reward, next_obs) = load_case(args.case)
    terms = learner.update(obs, action, reward, next_obs, dt.Rng(int(meta['noise_seed'])))
    terms['reward'] = reward.mean().item()
    failures = []

    def compare(name, ours, theirs, rtol, atol=1e-6):
        ok = abs(ours - theirs) <= atol + rtol * abs(ours)
        print(f'{"ok  " if ok else "FAIL"} {name:34s} denoise {ours:.9g}  torch {theirs:.9g}')
        if not ok:
            failures.append(name)

    print(f'== {meta["case"]}: {obs.shape[0]} transitions, features {obs.shape[1]}, actions {action.shape[1]}')
    for key in ('q_loss', 'actor_loss', 'alpha_loss', 'alpha', 'q_mean', 'target_mean', 'log_prob', 'reward',
                'q_grad_norm', 'actor_grad_norm'):
        compare('sac.' + key, float(meta['sac.' + key]), terms[key], args.rtol)
    # Parameters after the update: the three Adam steps and the Polyak targets.
    worst, where = dt.worst_parameter_diff(learner, tensors)
    compare(f'after-update params (max abs diff, {where})', 0.0, worst, 0.0, atol=args.atol_params)
    if failures:
        print(f'sac_torch check: {len(failures)} mismatches: {", ".join(failures)}')
        return 1
    print('sac_torch check: losses, gradient norms and updated parameters agree')
    return 0


def time_update(args):
    torch.set_num_threads(args.threads)
    learner, _, _, batch = load_case(args.case, with_after=False)
    noise = dt.FastNoise()
    run = lambda: learner.update(*batch, noise)
    run()  # two warm-ups, as ours (lib/nn/bench.cpp time_runs)
    run()
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print('RESULT ' + json.dumps({'mode': 'sac', 'threads': args.threads, 'repeats': args.repeats,
                                  'median_s': statistics.median(times), 'min_s': min(times), 'peak_rss_mib': peak,
                                  'torch': torch.__version__}))
    return 0


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest='command', required=True)
    c = sub.add_parser('check', help='compare with the losses recorded in the case')
    c.add_argument('case')
    c.add_argument('--rtol', type=float, default=2e-4, help='relative tolerance of losses and norms')
    c.add_argument('--atol-params', type=float, default=1e-4, help='absolute tolerance of parameters (as denoise_torch.py)')
    c.add_argument('--threads', type=int, default=1)
    t = sub.add_parser('time', help='time successive updates on the case')
    t.add_argument('case')
    t.add_argument('--mode', choices=['sac'], default='sac', help='the only mode (the CLI passes it)')
    t.add_argument('--threads', type=int, default=2)
    t.add_argument('--repeats', type=int, default=3)
    args = p.parse_args()
    return check(args) if args.command == 'check' else time_update(args)


if __name__ == '__main__':
    sys.exit(main())
