#!/usr/bin/python3
"""torch_model_fit: the PyTorch twin of bench/train/model_fit.cpp.

It trains a fresh world model alone on the replay episodes of a run directory, holds the last E episodes
out, and every K updates prints the train and held-out reward MSE and R^2 (the fraction of reward variance
explained), in model_fit's format. The networks, loss and optimiser step are the PyTorch reference in
/work/shared/anchors/torch_ref/bench_wm.py, which mirrors the official Denoised MDP code. This script does
not copy them: it imports that module and reuses World, Encoder, Decoder, wm_forward_loss and OptimWrapper's
Adam. Compare the two learning curves update by update. If torch generalises reward to held-out episodes
and our C++ world model does not, our model has a bug. If neither does, the cause is the data or the compute.

Run it next to model_fit with the same arguments. Use Debian's python3-torch: /usr/bin/python3 has torch
1.13 and numpy. Torch's BLAS should be OpenBLAS (libopenblas0-pthread, the Debian alternative in use here),
not the reference BLAS.

  build/bin/model_fit /work/runs/Q --batch 16 --chunk 32 --updates 3000 --eval-every 250 --holdout 8 --threads 2
  /usr/bin/python3 bench/train/torch_model_fit.py /work/runs/Q --batch 16 --chunk 32 --updates 3000 --eval-every 250 --holdout 8 --threads 2

(build/bin/model_fit is where the default build puts it.) For model_fit's `--set model.cnn_depth=16`, pass
`--cnn-depth 16` here (`--set model.cnn_depth=16` is also accepted). bench_wm's Encoder and Decoder take a
filter base `fb`, but its World always builds the default of 32. So for another depth this script replaces
world.encoder_model and world.observation_model with bench_wm.Encoder(fb=D) and bench_wm.Decoder(fb=D).

What it mirrors, from model_fit and our quick preset with beta_y = 1:
  * Episodes: RUN/replay/episode-NNNNNN.safetensors, read from index 0 up to the first missing file. The
    safetensors format is parsed with numpy: an 8-byte little-endian header length, a JSON header, then raw
    bytes. The files hold actions F32 [N, A], rewards F32 [N] and frames U8 [N, 64, 64, 3]. Entry t holds
    (a_{t-1}, r_t, o_t), and entry 0 is (0, 0, reset frame). The last E episodes are held out. Reward mean
    and variance are taken per step over entries t >= 1 of each split.
  * Chunks, as in lib/train/replay.cpp: an episode of N entries has weight N - L + 1 and a uniform start in
    [0, N - L]. One uniform draw over all chunk starts picks both. `--official-sampling` gives the
    official rule instead (algorithm.md section 3): weight max(0, N - L), start in [0, N - L).
    The batch is time-major: actions [L, B, A], rewards [L, B], and obs [L, B, 3, 64, 64] =
    uint8 / 255 - 0.5, as in model::frames_to_model_input. This is the layout bench_wm.make_data builds.
  * Loss: bench_wm.wm_forward_loss, i.e. -log N(o; mu, 1) summed over pixels, plus -log N(r; r_x + r_y, 1),
    plus alpha * (mean max(KL_x, 3) + beta_y * mean KL_y).
  * Optimiser: Adam, lr 6e-4, eps 1e-7, betas (0.9, 0.999), over the transition, reward, encoder and
    decoder, with the global gradient norm clipped to 100.
  * Defaults: alpha 1, beta_y 1 (bench_wm's own default is 0.25), free nats 3 on KL_x, batch 16,
    chunk 32.
  * Printed terms are window means since the last eval. kl_x is printed without the clamp, as model_fit
    prints it; bench_wm's own kl_x term is the clamped one. The grad norm is the norm before clipping.
  * Held-out reward MSE: 4 batches, drawn each eval by a sampler reseeded with 13, so every eval sees the
    same chunks. They go through a no-grad forward pass whose posterior noise comes from the training noise
    stream, as in model_fit.
  * Timing: after each eval line the seconds per update go to stderr, so stdout matches model_fit's
    format line for line.

The two programs' random streams differ (parameter init, replay sampling, noise). Compare the curves, not
single numbers. bench_wm fixes the latent sizes (x and y: belief 120, state 20; no z), the embedding
(1024), the decoder hidden layer (1024), the reward hidden layers (400), min_std (0.1) and 64x64 frames.
If RUN/config.toml asks for anything else, the script warns on stderr, because model_fit would then train a
different model.

Options: RUN [--batch B] [--chunk L] [--updates N] [--eval-every K] [--holdout E] [--threads T]
         [--seed S] [--lr X] [--beta-y X] [--cnn-depth D] [--set key=value]... [--official-sampling]
         [--no-jit] [--torch-ref DIR]
"""

import argparse
import json
import os
import sys
import time

import numpy as np

DEFAULT_TORCH_REF = '/work/shared/anchors/torch_ref'

# --set keys this twin understands (model_fit's config names) -> attribute of the parsed options.
SET_KEYS = {
    'model.cnn_depth': ('cnn_depth', int),
    'model.lr': ('lr', float),
    'model.adam_eps': ('adam_eps', float),
    'model.grad_clip': ('grad_clip', float),
    'model.kl.alpha': ('alpha', float),
    'model.kl.beta_y': ('beta_y', float),
    'model.kl.free_nats_x': ('free_nats_x', float),
}

# Keys of RUN/config.toml that bench_wm cannot change; a run asking for other values gets a warning.
FIXED_KEYS = {
    'model.x.belief_size': 120, 'model.x.state_size': 20, 'model.y.belief_size': 120, 'model.y.state_size': 20,
    'model.z.belief_size': 0, 'model.z.state_size': 0, 'model.embedding_size': 1024, 'model.decoder_hidden': 1024,
    'model.reward_hidden': 400, 'model.min_std': 0.1, 'model.kl.beta_x': 1.0, 'model.kl.beta_free_nats_x': -1.0,
    'model.kl.free_nats_y': 0.0, 'model.kind': 'denoised',
}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('run', help='run directory holding replay/episode-NNNNNN.safetensors')
    p.add_argument('--batch', type=int, default=16)
    p.add_argument('--chunk', type=int, default=32)
    p.add_argument('--updates', type=int, default=2000)
    p.add_argument('--eval-every', type=int, default=200)
    p.add_argument('--holdout', type=int, default=3)
    p.add_argument('--threads', type=int, default=2)
    p.add_argument('--seed', type=int, default=1, help='parameter init and noise (torch) and replay sampling')
    p.add_argument('--lr', type=float, default=6e-4)
    p.add_argument('--beta-y', type=float, default=1.0)
    p.add_argument('--alpha', type=float, default=1.0)
    p.add_argument('--free-nats-x', type=float, default=3.0)
    p.add_argument('--adam-eps', type=float, default=1e-7)
    p.add_argument('--grad-clip', type=float, default=100.0)
    p.add_argument('--cnn-depth', type=int, default=32, help='filter base of encoder and decoder (bench_wm fb)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='model_fit-style override, one of: ' + ', '.join(SET_KEYS))
    p.add_argument('--official-sampling', action='store_true',
                   help='official chunk starts [0, N-L) weighted by N-L instead of replay.cpp\'s [0, N-L]')
    p.add_argument('--no-jit', action='store_true', help='run the RSSM loop eagerly instead of TorchScript')
    p.add_argument('--torch-ref', default=DEFAULT_TORCH_REF, help='directory holding bench_wm.py')
    a = p.parse_args(argv)
    for s in a.set:
        key, eq, value = s.partition('=')
        if not eq or key.strip() not in SET_KEYS:
            p.error(f'--set {s}: supported keys are {", ".join(SET_KEYS)}')
        attr, cast = SET_KEYS[key.strip()]
        setattr(a, attr, cast(value.strip()))
    if a.batch < 1 or a.chunk < 1 or a.updates < 1 or a.eval_every < 1 or a.holdout < 1 or a.threads < 1:
        p.error('batch, chunk, updates, eval-every, holdout and threads must be positive')
    return a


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
                             'are not [N, 64, 64, 3] uint8, [N, A], [N] (bench_wm is 64x64x3 only)')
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
    """(actions [L,B,A], rewards [L,B], obs [L,B,3,64,64] in [-0.5, 0.5]): bench_wm.make_data's layout."""
    frames, actions, rewards = sample
    obs = torch.from_numpy(frames).permute(0, 1, 4, 2, 3).float().div_(255).sub_(0.5).contiguous()
    return torch.from_numpy(actions), torch.from_numpy(rewards), obs


# ----------------------------------------------------------------------------------------------
# bench_wm import and the model
# ----------------------------------------------------------------------------------------------
def import_bench_wm(torch_ref, threads):
    """bench_wm parses sys.argv when it is imported and sets OMP_NUM_THREADS before it imports torch. So
    give it an argv of its own."""
    if not os.path.exists(os.path.join(torch_ref, 'bench_wm.py')):
        raise SystemExit(f'torch_model_fit: no bench_wm.py in {torch_ref} (see --torch-ref)')
    os.environ['OMP_NUM_THREADS'] = str(threads)
    sys.path.insert(0, torch_ref)
    saved = sys.argv
    sys.argv = [os.path.join(torch_ref, 'bench_wm.py'), '--threads', str(threads)]
    try:
        import bench_wm
    finally:
        sys.argv = saved
    return bench_wm


def check_run_config(run, a):
    path = os.path.join(run, 'config.toml')
    if not os.path.exists(path):
        return
    try:
        import tomllib
        with open(path, 'rb') as f:
            cfg = tomllib.load(f)
    except Exception as e:  # noqa: BLE001  (advisory check only)
        print(f'# warning: cannot read {path}: {e}', file=sys.stderr)
        return

    def flat(d, prefix=''):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, prefix + k + '.')
            else:
                yield prefix + k, v
    values = dict(flat(cfg))
    used = {k: getattr(a, attr) for k, (attr, _) in SET_KEYS.items()}
    for k, want in list(used.items()) + list(FIXED_KEYS.items()):
        if k not in values:
            continue
        have = values[k]
        same = have == want if isinstance(want, str) else abs(float(have) - float(want)) <= 1e-6 * max(1.0, abs(float(want)))
        if not same:
            fixed = ' (fixed in bench_wm)' if k in FIXED_KEYS else ''
            print(f'# warning: {path} has {k} = {have}, this twin uses {want}{fixed}; model_fit uses the run\'s value'
                  ' unless it is given the matching --set', file=sys.stderr)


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
    check_run_config(a.run, a)

    bw = import_bench_wm(a.torch_ref, a.threads)
    torch = bw.torch
    torch.set_num_threads(a.threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass
    bw.no_jit_fuser()
    # Loss weights and Adam eps are module globals that bench_wm reads at call time.
    bw.ALPHA, bw.BETA_X, bw.BETA_Y, bw.FREE_NATS_X, bw.ADAM_EPS = a.alpha, 1.0, a.beta_y, a.free_nats_x, a.adam_eps

    class World(bw.World):
        """bench_wm.World with a chosen CNN depth, and the last RSSM roll-out kept so that we can log the
        unclamped KL_x the way model_fit does."""

        def __init__(self, action_size, cnn_depth, use_jit):
            super().__init__(action_size, use_jit=use_jit)
            if cnn_depth != bw.FILTER_BASE:
                self.encoder_model = bw.Encoder(fb=cnn_depth)
                self.observation_model = bw.Decoder(fb=cnn_depth)
            self.last_rollout = None

        @property
        def trans(self):
            inner = bw.World.trans.fget(self)

            def run(*args):
                out = inner(*args)
                self.last_rollout = out
                return out
            return run

    def raw_kls(world):
        with torch.no_grad():
            (_xb, _xpst, xpm, xps, _xqst, xqm, xqs, _yb, _ypst, ypm, yps, _yqst, yqm, yqs) = world.last_rollout
            kl = lambda qm, qs, pm, ps: bw.D.kl_divergence(bw.D.Normal(qm, qs), bw.D.Normal(pm, ps)).sum(-1).mean()
            return float(kl(xqm, xqs, xpm, xps)), float(kl(yqm, yqs, ypm, yps))

    A = tr[0]['actions'].shape[1]
    torch.manual_seed(a.seed)
    world = World(A, a.cnn_depth, use_jit=not a.no_jit)
    opt = bw.OptimWrapper(world.model_learning_parameters(), a.lr, clip=a.grad_clip)

    def train_step(data):
        # == bench_wm.wm_train_step (wm_forward_loss, then OptimWrapper.step), keeping the pre-clip norm.
        total, losses, _ = bw.wm_forward_loss(world, data)
        opt.opt.zero_grad()
        torch.autograd.backward(total, inputs=opt.params)
        norm = torch.nn.utils.clip_grad_norm_(opt.params, opt.clip, norm_type=2)
        opt.opt.step()
        return losses, float(norm)

    train_sampler, test_sampler = Sampler(tr, a.official_sampling), Sampler(te, a.official_sampling)
    replay_rng = np.random.default_rng([a.seed, 11])
    rew_sum = obs_sum = klx_sum = kly_sum = norm_sum = 0.0
    window, t_window = 0, 0.0
    for u in range(1, a.updates + 1):
        t0 = time.perf_counter()
        data = to_model_batch(torch, train_sampler.sample(a.batch, a.chunk, replay_rng))
        losses, norm = train_step(data)
        klx, kly = raw_kls(world)
        t_window += time.perf_counter() - t0
        rew_sum += float(losses['reward_mse'])
        obs_sum += float(losses['obs_mse'])
        klx_sum += klx
        kly_sum += kly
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
                    batch = to_model_batch(torch, test_sampler.sample(a.batch, a.chunk, eval_rng))
                    _, l, _ = bw.wm_forward_loss(world, batch)
                    test_mse += float(l['reward_mse']) / eval_batches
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
