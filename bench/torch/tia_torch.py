#!/usr/bin/python3
"""PyTorch reference of denoise's TIA world-model update (model.kind = tia; lib/model/tia.h, tia_family.cpp;
shared/specs/tia.md) and of the backprop policy update on its task latent.

The yardstick of `denoise bench train --torch --model tia`, never a dependency of the product. Written from
denoise's own definitions, layer for layer and in the same order of random draws, so that on the same case
it computes the same losses:

  tia_torch.py check CASE [--rtol R]     compare our loss terms, gradient norms and updated parameters with
                                          the ones recorded in CASE; exit 1 on a mismatch
  tia_torch.py time CASE --mode model|policy --threads T --repeats R
                                          time the update (median of R after two warm-ups) and print one
                                          line 'RESULT {"median_s": ..., "peak_rss_mib": ...}'

CASE is written by dn_bench_train_write_case for a TIA configuration (`denoise bench train --model tia
--write-case FILE`), as for denoise_torch.py: parameters before ("before.*") and after ("after.*") one model
update and one policy update, the synthetic batch, the policy's start states, and as metadata the resolved
config, the noise seed and every loss term of the model update ("model.terms.<name>").

The model update (TiaFamily::step):
  forward     two encoders and two single-latent action-conditioned RSSMs over the chunk from zero states;
              per step the task posterior draws its noise, then the distractor's (one stream); f = [h, s]
  adversary   model.tia.reward_opt_iters Adam steps (lr model.tia.reward_lr) of the adversarial reward head
              on the stop-gradient distractor features: -log N(r; R-(sg f-), 1), clipped at model.grad_clip
  images      mask decoders (6 channels: RGB mean + 3 mask features) on x * 0.5 + sg(x) * 0.5 of each
              branch's features; m = sigmoid(conv1x1([c+, c-])); mu = mu- + m (mu+ - mu-); the
              distractor-only decoder (3 channels) on f-
  losses      L_task = max(mean KL+, free_nats) kl_scale + NLL_joint + reward_scale NLL_r+
              L_dis  = max(mean KL-, free_nats) distractor_kl_scale - adversarial_scale NLL_r- + NLL_joint
                       + distractor_recon_scale NLL_only
              (NLL: -log N(., 1) summed over a row's elements with its constant, averaged over the rows)
  steps       one backward of L_task + L_dis (the adversarial head frozen); the task, distractor and decode
              groups each clipped at model.grad_clip, then each stepped by its own Adam (eps model.adam_eps)
The policy update is denoise_torch.py's, on the task RSSM's prior and the task reward head.

Runs with Debian's python3-torch (1.13).
"""
import os
import sys
import tomllib
from types import SimpleNamespace

import torch
import torch.nn as nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import denoise_torch as dt  # noqa: E402  (Rng, safetensors, Encoder, Decoder, Transition, mlp, Actor, Learner)

PREFIX = 'model.tia.'
# TiaFamily's loss terms, as the case records them under "model.terms.<name>".
TERMS = ('loss/total', 'loss/task', 'loss/distractor', 'loss/obs', 'loss/obs_only', 'loss/reward',
         'loss/reward_adversary', 'loss/kl_x', 'loss/kl_y', 'mse/obs', 'mse/reward', 'mse/reward_x',
         'mse/reward_adversary', 'mask/mean')


def single(belief, state):
    """The sizes of a single-latent RSSM (denoise_torch.Sizes with y and z disabled)."""
    return SimpleNamespace(xb=belief, xs=state, yb=0, ys=0, zb=0, zs=0, z_uses_y=False, has_y=False, has_z=False,
                           xf=belief + state, yf=0, zf=0, full=belief + state)


def unit_gaussian_nll(mean, target, rows, elements):
    """-log N(target; mean, 1) summed over each row's elements, averaged over rows; and the squared sum."""
    sq = ((mean - target) ** 2).sum()
    return sq * (0.5 / rows) + 0.5 * elements * dt.LOG_2PI, sq


def half_gradient(x):
    """The same values, half of the gradient (tia_family.cpp half_gradient)."""
    return x * 0.5 + x.detach() * 0.5


class TiaModel(nn.Module):
    """TiaNetwork (lib/model/tia.cpp); registration order irrelevant: parameters load by name."""

    def __init__(self, c, action_dim, image_size):
        super().__init__()
        self.c, self.image_size = c, image_size
        act, norm = c['model.cnn_activation'], c['model.cnn_norm'] == 'channel'
        depth, emb, hidden = c['model.cnn_depth'], c['model.embedding_size'], c['model.decoder_hidden']
        self.task_sizes = single(c['model.x.belief_size'], c['model.x.state_size'])
        self.distractor_sizes = single(c['model.y.belief_size'], c['model.y.state_size'])
        xf, yf = self.task_sizes.xf, self.distractor_sizes.xf
        self.task_encoder = dt.Encoder(image_size, depth, emb, act, norm)
        self.distractor_encoder = dt.Encoder(image_size, depth, emb, act, norm)
        self.task_transition = dt.Transition(self.task_sizes, action_dim, emb, c['model.min_std'])
        self.distractor_transition = dt.Transition(self.distractor_sizes, action_dim, emb, c['model.min_std'])
        self.task_decoder = dt.Decoder(image_size, xf, hidden, depth, act, norm, out_channels=6)
        self.distractor_decoder = dt.Decoder(image_size, yf, hidden, depth, act, norm, out_channels=6)
        self.distractor_only_decoder = dt.Decoder(image_size, yf, hidden, depth, act, norm, out_channels=3)
        self.mask = nn.Conv2d(6, 1, 1, 1)
        rh = c['model.reward_hidden']
        self.task_reward = dt.mlp(xf, [rh, rh], 1)
        self.adversarial_reward = dt.mlp(yf, [rh, rh], 1)

    # What denoise_torch.Learner.policy_update reads: the task branch is the signal.
    s = property(lambda self: self.task_sizes)
    transition = property(lambda self: self.task_transition)
    reward_x = property(lambda self: self.task_reward)

    def observe(self, images, actions, rng):
        """Both branches over the chunk: features [T*B, F] (time-major) and the per-step KLs [T, B]."""
        T, B = actions.shape[0], actions.shape[1]
        et = self.task_encoder(images).reshape(T, B, -1)
        ed = self.distractor_encoder(images).reshape(T, B, -1)
        ts, ds = self.task_sizes, self.distractor_sizes
        task = {'hx': torch.zeros(B, ts.xb), 'sx': torch.zeros(B, ts.xs)}
        dist = {'hx': torch.zeros(B, ds.xb), 'sx': torch.zeros(B, ds.xs)}
        kl_t, kl_d, ft, fd = [], [], [], []
        for t in range(T):
            task, d_t = self.task_transition.observe_step(task, actions[t], et[t], rng)
            dist, d_d = self.distractor_transition.observe_step(dist, actions[t], ed[t], rng)
            kl_t.append(dt.kl_sum(*d_t['post_x'], *d_t['prior_x']))
            kl_d.append(dt.kl_sum(*d_d['post_x'], *d_d['prior_x']))
            ft.append(torch.cat([task['hx'], task['sx']], 1))
            fd.append(torch.cat([dist['hx'], dist['sx']], 1))
        return torch.cat(ft, 0), torch.cat(fd, 0), torch.stack(kl_t, 0), torch.stack(kl_d, 0)

    def compose(self, ft, fd):
        """mu_joint = mu- + m (mu+ - mu-), m = sigmoid(conv1x1([c+, c-])); and m."""
        task_mean, task_mask = self.task_decoder(ft).split([3, 3], 1)
        dist_mean, dist_mask = self.distractor_decoder(fd).split([3, 3], 1)
        m = torch.sigmoid(self.mask(torch.cat([task_mask, dist_mask], 1)))
        return dist_mean + m * (task_mean - dist_mean), m


def parameters_of(*modules):
    return [p for m in modules for p in m.parameters()]


class TiaLearner(dt.Learner):
    """TiaFamily's four Adams, and the backprop actor and value with theirs."""

    def __init__(self, c, action_dim, image_size):
        self.c = c
        m = self.model = TiaModel(c, action_dim, image_size)
        xf = m.task_sizes.xf
        self.actor = dt.Actor(c, xf, action_dim)
        self.value = dt.mlp(xf, [c['policy.hidden']] * c['policy.value_layers'], 1)
        lr, eps = c['model.lr'], c['model.adam_eps']
        self.groups = [parameters_of(m.task_encoder, m.task_transition, m.task_reward),
                       parameters_of(m.distractor_encoder, m.distractor_transition, m.distractor_only_decoder),
                       parameters_of(m.task_decoder, m.distractor_decoder, m.mask)]
        self.group_opts = [torch.optim.Adam(g, lr=lr, eps=eps) for g in self.groups]
        self.adversary = list(m.adversarial_reward.parameters())
        self.adversary_opt = torch.optim.Adam(self.adversary, lr=c['model.tia.reward_lr'], eps=eps)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c['policy.actor_lr'], eps=eps)
        self.value_opt = torch.optim.Adam(self.value.parameters(), lr=c['policy.value_lr'], eps=eps)

    def named_parameters(self):
        for prefix, mod in ((PREFIX, self.model), ('policy.backprop.actor.', self.actor),
                            ('policy.backprop.value.', self.value)):
            for name, p in mod.named_parameters():
                yield prefix + name, p

    def model_update(self, images, actions, rewards, rng):
        c, m = self.c, self.model
        T, B = actions.shape[0], actions.shape[1]
        N, S = T * B, m.image_size
        pixels = 3 * S * S
        clip = c['model.grad_clip']
        r = rewards.reshape(N, 1)
        ft, fd, kl_t, kl_d = m.observe(images, actions, rng)

        # The adversarial head first, on the stop-gradient distractor features of this batch.
        inner = fd.detach()
        for _ in range(c['model.tia.reward_opt_iters']):
            self.adversary_opt.zero_grad()
            unit_gaussian_nll(m.adversarial_reward(inner), r, N, 1)[0].backward()
            torch.nn.utils.clip_grad_norm_(self.adversary, clip)
            self.adversary_opt.step()

        for p in self.adversary:  # moved only by its own steps (denoise's FreezeGuard)
            p.requires_grad_(False)
        joint, mask = m.compose(half_gradient(ft), half_gradient(fd))
        obs, obs_sq = unit_gaussian_nll(joint, images, N, pixels)
        only, _ = unit_gaussian_nll(m.distractor_only_decoder(fd), images, N, pixels)
        reward, reward_sq = unit_gaussian_nll(m.task_reward(ft), r, N, 1)
        adversary, adversary_sq = unit_gaussian_nll(m.adversarial_reward(fd), r, N, 1)
        klt, kld = kl_t.mean(), kl_d.mean()
        fn = c['model.tia.free_nats']
        clamped = lambda k: k.clamp(min=fn) if fn > 0 else k
        scale = c['model.reward_scale']
        loss_task = clamped(klt) * c['model.tia.kl_scale'] + obs + (reward if scale == 1.0 else reward * scale)
        loss_dist = clamped(kld) * c['model.tia.distractor_kl_scale'] - adversary * c['model.tia.adversarial_scale'] + \
            obs + only * c['model.tia.distractor_recon_scale']
        loss = loss_task + loss_dist
        for opt in self.group_opts:
            opt.zero_grad()
        loss.backward()
        for p in self.adversary:
            p.requires_grad_(True)
        sq = 0.0
        for group in self.groups:
            sq += torch.nn.utils.clip_grad_norm_(group, clip).item() ** 2
        for opt in self.group_opts:
            opt.step()
        reward_mse = reward_sq.item() / N
        terms = {'loss/total': loss.item(), 'loss/task': loss_task.item(), 'loss/distractor': loss_dist.item(),
                 'loss/obs': obs.item(), 'loss/obs_only': only.item(), 'loss/reward': reward.item(),
                 'loss/reward_adversary': adversary.item(), 'loss/kl_x': klt.item(), 'loss/kl_y': kld.item(),
                 'mse/obs': obs_sq.item() / (N * pixels), 'mse/reward': reward_mse, 'mse/reward_x': reward_mse,
                 'mse/reward_adversary': adversary_sq.item() / N, 'mask/mean': mask.mean().item(),
                 'grad_norm': sq ** 0.5}
        return terms, ft.detach()


def load_case(path, with_after=True):
    tensors, meta = dt.load_safetensors(path, lambda name: with_after or not name.startswith('after.'))
    config = dt.flatten(tomllib.loads(meta['config']))
    if config['model.kind'] != 'tia':
        raise SystemExit(f'{path}: model.kind = {config["model.kind"]}, not tia: its reference is denoise_torch.py')
    learner = TiaLearner(config, int(meta['action_dim']), int(meta['image_size']))
    learner.load(tensors, 'before.')
    return learner, tensors, meta


def check(args):
    torch.set_num_threads(args.threads)
    learner, tensors, meta = load_case(args.case)
    noise_level = dt.NoiseLevelGradients(learner.group_opts + [learner.adversary_opt, learner.actor_opt, learner.value_opt])
    rng = dt.Rng(int(meta['noise_seed']))
    images, actions, rewards = tensors['batch.images'], tensors['batch.actions'], tensors['batch.rewards']
    model_terms, ft = learner.model_update(images, actions, rewards, rng)
    start = tensors['policy.start']
    start_diff = (ft - start).abs().max().item()
    policy_terms = learner.policy_update(start, rng)
    failures = []

    def compare(name, ours, theirs, rtol, atol=1e-6):
        ok = abs(ours - theirs) <= atol + rtol * abs(ours)
        print(f'{"ok  " if ok else "FAIL"} {name:34s} denoise {ours:.9g}  torch {theirs:.9g}')
        if not ok:
            failures.append(name)

    for key in TERMS:
        compare('model.' + key, float(meta['model.terms.' + key]), model_terms[key], args.rtol)
    compare('model.grad_norm', float(meta['model.grad_norm']), model_terms['grad_norm'], args.rtol)
    compare('policy.start (max abs diff)', 0.0, start_diff, 0.0, atol=args.atol_params)
    for key in ('actor_loss', 'value_loss', 'actor_grad_norm', 'value_grad_norm', 'imagined_reward', 'entropy'):
        if key in policy_terms:
            compare('policy.' + key, float(meta['policy.' + key]), policy_terms[key], args.rtol)
    # Parameters after both updates: the adversary's inner steps, the groups' clips and Adams, the policy's;
    # but for the elements whose gradient was at float-noise level at one of their Adam steps (at most 1%
    # of all elements may be).
    worst, where, left_out, total = noise_level.worst_parameter_diff(learner, tensors)
    compare(f'after-update params (max abs diff, {where})', 0.0, worst, 0.0, atol=args.atol_params)
    compare(f'noise-level gradient elements ({left_out} of {total}, left out above)', 0.0, left_out / total, 0.0,
            atol=1e-2)
    if failures:
        print(f'tia_torch check: {len(failures)} mismatches: {", ".join(failures)}')
        return 1
    print('tia_torch check: losses, gradient norms and updated parameters agree')
    return 0


def main():
    return dt.main(doc=__doc__, check_case=check, load=load_case)


if __name__ == '__main__':
    sys.exit(main())
