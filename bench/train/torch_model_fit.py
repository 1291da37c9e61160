#!/usr/bin/python3
"""torch_model_fit: the PyTorch twin of bench/train/model_fit.cpp.

It trains a fresh world model alone on the replay episodes of a run directory, holds the last E episodes
out, and every K updates prints the train and held-out reward MSE and R^2 (the fraction of reward variance
explained), in model_fit's format. The world model is the project's PyTorch reference
(bench/torch/denoise_torch.py, checked loss-equal to ours by the cli_torch_reference test), built from the
run's own config.toml with the --set overrides, as model_fit builds ours. If torch generalises reward to
held-out episodes and our C++ world model does not, our model has a bug; if neither does, the cause is the
data or the compute.

Run it next to model_fit with the same arguments, with Debian's python3-torch (/usr/bin/python3) and
OpenBLAS as torch's BLAS (libopenblas0-pthread), not the reference BLAS:

  build/bin/model_fit /work/runs/Q --batch 16 --chunk 32 --updates 3000 --eval-every 250 --holdout 8 --threads 2
  /usr/bin/python3 bench/train/torch_model_fit.py /work/runs/Q --batch 16 --chunk 32 --updates 3000 --eval-every 250 --holdout 8 --threads 2

What it mirrors of model_fit:
  * Episodes: RUN/replay/episode-NNNNNN.safetensors, read from index 0 up to the first missing file (actions
    F32 [N, A], rewards F32 [N], frames U8 [N, 64, 64, 3]; entry t holds (a_{t-1}, r_t, o_t)). The last E
    episodes are held out. Reward mean and variance are taken per step over entries t >= 1 of each split.
  * Chunks, as in lib/train/replay.cpp: an episode of N entries has weight N - L + 1 and a uniform start in
    [0, N - L]; `--official-sampling` gives the official rule (weight max(0, N - L), start in [0, N - L)).
    Batches are time-major, frames as uint8 / 255 - 0.5.
  * Loss, Adam and clipping: the reference's, with the run's config (model.lr, model.adam_eps,
    model.grad_clip, the KL weights and sizes).
  * Printed terms are window means since the last eval; kl_x is unclamped; the grad norm is before clipping.
  * Held-out reward MSE: 4 batches, drawn each eval by a sampler reseeded with 13 (the same chunks every
    eval), through a no-grad forward pass.
  * Timing: after each eval line the seconds per update go to stderr.

The random streams differ from model_fit's (init, replay sampling, noise): compare curves, not numbers.

Options: RUN [--batch B] [--chunk L] [--updates N] [--eval-every K] [--holdout E] [--threads T]
         [--seed S] [--set key=value]... [--official-sampling]
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'torch'))
import denoise_torch  # noqa: E402  (bench/torch/denoise_torch.py)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('run', help='run directory holding config.toml and replay/episode-NNNNNN.safetensors')
    p.add_argument('--batch', type=int, default=16)
    p.add_argument('--chunk', type=int, default=32)
    p.add_argument('--updates', type=int, default=2000)
    p.add_argument('--eval-every', type=int, default=200)
    p.add_argument('--holdout', type=int, default=3)
    p.add_argument('--threads', type=int, default=2)
    p.add_argument('--seed', type=int, default=1, help='parameter init and noise (torch) and replay sampling')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE', help='a config key of the run, as model_fit takes it')
    p.add_argument('--official-sampling', action='store_true',
                   help='official chunk starts [0, N-L) weighted by N-L instead of replay.cpp\'s [0, N-L]')
    a = p.parse_args(argv)
    if a.batch < 1 or a.chunk < 1 or a.updates < 1 or a.eval_every < 1 or a.holdout < 1 or a.threads < 1:
        p.error('batch, chunk, updates, eval-every, holdout and threads must be positive')
    return a


def run_config(run, settings):
    """RUN/config.toml as dotted keys, with --set key=value applied (typed like the run's value)."""
    import tomllib
    path = os.path.join(run, 'config.toml')
    if not os.path.exists(path):
        raise SystemExit(f'torch_model_fit: no {path}')
    with open(path, 'rb') as f:
        config = denoise_torch.flatten(tomllib.load(f))
    for s in settings:
        key, eq, value = s.partition('=')
        key = key.strip()
        if not eq or key not in config:
            raise SystemExit(f'--set {s}: not a key of {path}')
        old = config[key]
        config[key] = (value.strip().lower() == 'true') if isinstance(old, bool) else type(old)(value.strip().strip('"'))
    return config


# ----------------------------------------------------------------------------------------------
# Episodes (safetensors parsed with numpy)
# ----------------------------------------------------------------------------------------------
ST_DTYPES = {'F32': '<f4', 'F64': '<f8', 'F16': '<f2', 'U8': 'u1', 'I8': 'i1', 'I16': '<i2', 'I32': '<i4',
             'I64': '<i8', 'U16': '<u2', 'U32': '<u4', 'U64': '<u8', 'BOOL': '?'}


def read_safetensors(path):
    with open(path, 'rb') as f:
        data = f.read()
    if len(data) < 8:
        raise ValueError(f'{path}: too short for a safetensors file')
    n = int.from_bytes(data[:8], 'little')
    if 8 + n > len(data):
        raise ValueError(f'{path}: header length {n} exceeds the file')
    header = json.loads(data[8:8 + n].decode('utf-8'))
    base = 8 + n
    tensors = {}
    for name, d in header.items():
        if name == '__metadata__':
            continue
        dtype = np.dtype(ST_DTYPES[d['dtype']])
        begin, end = d['data_offsets']
        count = int(np.prod(d['shape'], dtype=np.int64))
        if end - begin != count * dtype.itemsize or base + end > len(data):
            raise ValueError(f'{path}: tensor {name} has bad data offsets')
        tensors[name] = np.frombuffer(data, dtype=dtype, count=count, offset=base + begin).reshape(d['shape'])
    return tensors, header.get('__metadata__', {})


def episode_path(run, index):
    return os.path.join(run, 'replay', 'episode-%06d.safetensors' % index)


def load_episodes(run):
    episodes = []
    while os.path.exists(episode_path(run, len(episodes))):
        path = episode_path(run, len(episodes))
        t, _ = read_safetensors(path)
        for k in ('frames', 'actions', 'rewards'):
            if k not in t:
                raise ValueError(f"{path}: no tensor '{k}'")
        n = t['rewards'].shape[0]
        if t['rewards'].ndim != 1 or t['frames'].shape != (n, 64, 64, 3) or t['actions'].ndim != 2 or \
                t['actions'].shape[0] != n or t['frames'].dtype != np.uint8:
            raise ValueError(f'{path}: shapes {t["frames"].shape} {t["actions"].shape} {t["rewards"].shape} '
                             'are not [N, 64, 64, 3] uint8, [N, A], [N] (the reference is 64x64x3 here)')
        episodes.append(dict(frames=t['frames'], actions=t['actions'].astype(np.float32),
                             rewards=t['rewards'].astype(np.float32)))
    return episodes


def reward_stats(episodes):
    """Per-step reward mean and variance over entries t >= 1, as model_fit computes them."""
    r = np.concatenate([e['rewards'][1:] for e in episodes]).astype(np.float64)
    mean = r.sum() / r.size
    return mean, (r * r).sum() / r.size - mean * mean


class Sampler:
    """Chunks that never cross an episode boundary, time-major, as train::ReplayBuffer::sample."""

    def __init__(self, episodes, official=False):
        self.episodes = episodes
        self.official = official

    def sample(self, batch, chunk, rng):
        extra = 0 if self.official else 1
        counts = np.array([max(0, len(e['rewards']) - chunk + extra) for e in self.episodes], dtype=np.int64)
        cumulative = np.cumsum(counts)
        total = int(cumulative[-1])
        if total == 0:
            raise ValueError(f'no episode has {chunk} entries to sample')
        A = self.episodes[0]['actions'].shape[1]
        frames = np.empty((chunk, batch, 64, 64, 3), dtype=np.uint8)
        actions = np.empty((chunk, batch, A), dtype=np.float32)
        rewards = np.empty((chunk, batch), dtype=np.float32)
        for b in range(batch):
            pick = int(rng.integers(total))
            e = int(np.searchsorted(cumulative, pick, side='right'))
            start = pick - (int(cumulative[e - 1]) if e > 0 else 0)
            ep = self.episodes[e]
            frames[:, b] = ep['frames'][start:start + chunk]
            actions[:, b] = ep['actions'][start:start + chunk]
            rewards[:, b] = ep['rewards'][start:start + chunk]
        return frames, actions, rewards


def to_model_batch(torch, sample):
    """(actions [L,B,A], rewards [L,B], obs [L,B,3,64,64] in [-0.5, 0.5]), time-major."""
    frames, actions, rewards = sample
    obs = torch.from_numpy(frames).permute(0, 1, 4, 2, 3).float().div_(255).sub_(0.5).contiguous()
    return torch.from_numpy(actions), torch.from_numpy(rewards), obs



def main():
    a = parse_args()
    episodes = load_episodes(a.run)
    if len(episodes) <= a.holdout:
        raise SystemExit(f'torch_model_fit: not enough episodes in {a.run}')
    tr, te = episodes[:-a.holdout], episodes[-a.holdout:]
    tr_mean, tr_var = reward_stats(tr)
    te_mean, te_var = reward_stats(te)
    print('episodes: %d train (reward mean %.3f var %.3f), %d held out (mean %.3f var %.3f)'
          % (len(tr), tr_mean, tr_var, len(te), te_mean, te_var), flush=True)
    config = run_config(a.run, a.set)

    torch = denoise_torch.torch
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    A = tr[0]['actions'].shape[1]
    world = denoise_torch.WorldModel(config, A, 64)
    params = list(world.parameters())
    opt = torch.optim.Adam(params, lr=config['model.lr'], eps=config['model.adam_eps'])
    noise = denoise_torch.FastNoise()

    def forward(batch):
        actions, rewards, obs = batch
        L, B = actions.shape[0], actions.shape[1]
        return world.observe(obs.reshape(L * B, 3, 64, 64), actions, rewards, noise)

    train_sampler, test_sampler = Sampler(tr, a.official_sampling), Sampler(te, a.official_sampling)
    replay_rng = np.random.default_rng([a.seed, 11])
    rew_sum = obs_sum = klx_sum = kly_sum = norm_sum = 0.0
    window, t_window = 0, 0.0
    for u in range(1, a.updates + 1):
        t0 = time.perf_counter()
        loss, terms, _ = forward(to_model_batch(torch, train_sampler.sample(a.batch, a.chunk, replay_rng)))
        opt.zero_grad()
        loss.backward()
        norm = float(torch.nn.utils.clip_grad_norm_(params, config['model.grad_clip']))
        opt.step()
        t_window += time.perf_counter() - t0
        rew_sum += terms['reward_mse']
        obs_sum += terms['obs_mse']
        klx_sum += terms['kl_x']
        kly_sum += terms.get('kl_y', 0.0)
        norm_sum += norm
        window += 1
        if u % a.eval_every == 0 or u == a.updates:
            # Held-out reward MSE on fixed batches (the eval sampler restarts, so every eval sees the same chunks).
            t1 = time.perf_counter()
            eval_rng = np.random.default_rng(13)
            test_mse = 0.0
            eval_batches = 4
            with torch.no_grad():
                for _ in range(eval_batches):
                    _, t, _ = forward(to_model_batch(torch, test_sampler.sample(a.batch, a.chunk, eval_rng)))
                    test_mse += t['reward_mse'] / eval_batches
            t_eval = time.perf_counter() - t1
            print('update %5d  train reward mse %.4f (R2 %.3f)  obs mse %.5f  kl_x %.2f kl_y %.2f  grad norm %.0f  '
                  '| held-out reward mse %.4f (R2 %.3f)'
                  % (u, rew_sum / window, 1 - rew_sum / window / tr_var, obs_sum / window, klx_sum / window,
                     kly_sum / window, norm_sum / window, test_mse, 1 - test_mse / te_var), flush=True)
            print('# %.2f s/update over the last %d updates, eval %.1f s' % (t_window / window, window, t_eval),
                  file=sys.stderr, flush=True)
            rew_sum = obs_sum = klx_sum = kly_sum = norm_sum = 0.0
            window, t_window = 0, 0.0


if __name__ == '__main__':
    main()
