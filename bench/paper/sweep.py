#!/usr/bin/env python3
"""The paper's comparison as a sweep over existing engines: GNU parallel on one machine, a Slurm job array on
a cluster. A grid file (bench/paper/grid.toml) names methods x env ids x seeds x env steps in blocks; every
run is one bench/paper/run_cell.sh call, which trains or resumes the run and measures it (eval, probe,
visualize), so a re-run skips what is done and continues what was stopped.

    sweep.py list   GRID [--root DIR] [--block NAME ...] [--all]
    sweep.py run    GRID [-j JOBS] [--threads T] [--denoise PATH] [--dry-run] ...
    sweep.py slurm  GRID --out FILE [--time H:M:S] [--partition P] [--max-parallel N] ...
    sweep.py archive GRID --to DIR ...
    sweep.py report GRID [--out DIR] [--denoise PATH] ...

`archive` copies the small files of every done cell (config, metrics, eval, probe, the visualize strip; no
checkpoints or replay) into a tree of the same layout, so the results outlive the run directories (the
project commits bench/paper/runs) and `report --root DIR` reads them as it reads the runs themselves.

Only the Python standard library (3.11: tomllib) and the denoise CLI are used; `run` needs GNU parallel
(Debian package `parallel`).
"""
import argparse
import json
import math
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUN_CELL = HERE / "run_cell.sh"
BLOCK_KEYS = {"name", "methods", "envs", "seeds", "steps", "preset", "learner", "threads", "eval_episodes",
              "probe_episodes", "set", "tag", "enabled"}
DEFAULT_KEYS = BLOCK_KEYS - {"name", "methods", "envs", "seeds", "enabled"}
# The distractor variants of the DMC ids, longest first (an id is <task>[_<variant>]; bare means noiseless).
# The model-free methods are their own policy learners: a block's `learner` does not apply to them (their runs
# are named by the method alone and train without --learner), and they have no noise latent and no decoder.
MODEL_FREE = {"state", "curl", "dbc", "pisac"}
VARIANTS = ["video_background_noisy_sensor", "video_background_camera_jitter", "video_background", "noiseless"]
VARIANT_TITLES = {"noiseless": "Noiseless", "video_background": "Video background",
                  "video_background_noisy_sensor": "Video + noisy sensor",
                  "video_background_camera_jitter": "Video + camera jitter"}


class GridError(Exception):
    pass


def split_env(env_id):
    """(task, variant) of an env id: reacher_easy_video_background -> (reacher_easy, video_background)."""
    for v in VARIANTS:
        if env_id.endswith("_" + v):
            return env_id[: -len(v) - 1], v
    return env_id, "noiseless"


@dataclass
class Run:
    env: str
    method: str
    learner: str
    seed: int
    preset: str
    threads: int
    eval_episodes: int
    probe_episodes: int
    sets: list
    tag: str
    path: Path
    steps: list = field(default_factory=list)
    blocks: list = field(default_factory=list)

    @property
    def label(self):
        return self.method + ("" if self.learner in ("backprop", "") else "-" + self.learner) + \
            ("-" + self.tag if self.tag else "")

    def cell_dir(self, steps):
        return self.path / f"cell-{steps}"

    def status(self, steps):
        """done, failed: <why>, started (a checkpoint exists) or not started."""
        cell = self.cell_dir(steps)
        if (cell / "done").exists():
            return "done"
        if (cell / "failed").exists():
            return "failed: " + (cell / "failed").read_text().strip()
        return "started" if (self.path / "ckpt").is_dir() else "not started"

    def command(self, denoise, threads=None):
        cmd = [str(RUN_CELL), str(self.path), "--env", self.env, "--model", self.method] + \
            (["--learner", self.learner] if self.learner else []) + [
               "--seed", str(self.seed), "--preset", self.preset, "--threads", str(threads or self.threads),
               "--eval-episodes", str(self.eval_episodes), "--probe-episodes", str(self.probe_episodes)]
        for s in self.steps:
            cmd += ["--steps", str(s)]
        for s in self.sets:
            cmd += ["--set", s]
        return cmd


def _as_list(value, key, block):
    items = value if isinstance(value, list) else [value]
    if not items:
        raise GridError(f"block '{block}': '{key}' is empty")
    return items


def load_grid(path, root=None, only=(), include_disabled=False):
    """The runs of the grid file, merged by run directory, in file order."""
    try:
        with open(path, "rb") as f:
            grid = tomllib.load(f)
    except OSError as e:
        raise GridError(f"cannot read the grid file {path}: {e.strerror}") from e
    except tomllib.TOMLDecodeError as e:
        raise GridError(f"{path}: {e}") from e
    unknown = set(grid) - {"root", "defaults", "block"}
    if unknown:
        raise GridError(f"{path}: unknown top-level key(s) {', '.join(sorted(unknown))}")
    defaults = grid.get("defaults", {})
    bad = set(defaults) - DEFAULT_KEYS
    if bad:
        raise GridError(f"{path}: unknown key(s) in [defaults]: {', '.join(sorted(bad))}")
    root = Path(root or grid.get("root", "runs/paper")).resolve()
    blocks = grid.get("block", [])
    if not blocks:
        raise GridError(f"{path}: no [[block]]")
    names = [b.get("name", "") for b in blocks]
    for want in only:
        if want not in names:
            raise GridError(f"{path}: no block named '{want}' (blocks: {', '.join(names)})")
    runs = {}
    for i, b in enumerate(blocks):
        name = b.get("name") or f"block {i + 1}"
        bad = set(b) - BLOCK_KEYS
        if bad:
            raise GridError(f"{path}: block '{name}': unknown key(s) {', '.join(sorted(bad))}")
        if only and name not in only:
            continue
        if not only and not include_disabled and not b.get("enabled", True):
            continue
        v = {**{"preset": "quick", "learner": "backprop", "steps": [100000], "threads": 1, "eval_episodes": 100,
                "probe_episodes": 10, "set": [], "tag": ""}, **defaults, **b}
        for key in ("methods", "envs", "seeds"):
            if key not in v:
                raise GridError(f"{path}: block '{name}' has no '{key}'")
        steps = sorted(int(s) for s in _as_list(v["steps"], "steps", name))
        sets = [str(s) for s in (v["set"] if isinstance(v["set"], list) else [v["set"]])]
        for s in sets:
            if "=" not in s or " " in s:
                raise GridError(f"{path}: block '{name}': set entry '{s}' is not key=value without spaces")
        for env in _as_list(v["envs"], "envs", name):
            for method in _as_list(v["methods"], "methods", name):
                for seed in _as_list(v["seeds"], "seeds", name):
                    if not isinstance(seed, int) or seed < 0:
                        raise GridError(f"{path}: block '{name}': seed {seed!r} is not a non-negative integer")
                    r = Run(env=env, method=method, learner="" if method in MODEL_FREE else v["learner"], seed=seed, preset=v["preset"],
                            threads=int(v["threads"]), eval_episodes=int(v["eval_episodes"]),
                            probe_episodes=int(v["probe_episodes"]), sets=sets, tag=v["tag"], path=Path())
                    r.path = root / env / r.label / f"seed{seed}"
                    old = runs.get(r.path)
                    if old is None:
                        r.blocks = [name]
                        r.steps = steps
                        runs[r.path] = r
                        continue
                    for attr in ("preset", "sets", "eval_episodes", "probe_episodes"):
                        if getattr(old, attr) != getattr(r, attr):
                            raise GridError(f"{path}: blocks '{old.blocks[0]}' and '{name}' give run {r.path} "
                                            f"different '{attr}' values; give one of them a tag")
                    old.steps = sorted(set(old.steps) | set(steps))
                    old.blocks.append(name)
    if not runs:
        raise GridError(f"{path}: no run selected (every block is disabled; --all or --block NAME selects them)")
    return root, list(runs.values())


def find_denoise(given):
    candidates = [given, os.environ.get("DENOISE"), str(HERE.parent.parent / "build" / "bin" / "denoise"),
                  shutil.which("denoise")]
    for c in candidates:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return str(Path(c).resolve())
    if given:
        raise GridError(f"--denoise {given}: not an executable file")
    raise GridError("cannot find the denoise CLI: give --denoise PATH or set DENOISE (tried $DENOISE, "
                    "build/bin/denoise of this checkout and the PATH)")


def cmd_list(args):
    root, runs = load_grid(args.grid, args.root, args.block, args.all)
    print(f"{len(runs)} runs under {root}")
    for r in runs:
        states = ", ".join(f"{s}: {r.status(s)}" for s in r.steps)
        print(f"  {r.path.relative_to(root)}  [{states}]")
    return 0


def report_failures(root, runs):
    """Prints every cell not done; returns how many there are."""
    bad = [(r, s, r.status(s)) for r in runs for s in r.steps if r.status(s) != "done"]
    for r, s, st in bad:
        print(f"NOT DONE {r.path.relative_to(root)} at {s} env steps: {st}", file=sys.stderr)
    return len(bad)


def cmd_run(args):
    root, runs = load_grid(args.grid, args.root, args.block, args.all)
    denoise = find_denoise(args.denoise)
    todo = [r for r in runs if any(r.status(s) != "done" for s in r.steps)]
    print(f"{len(runs)} runs, {len(runs) - len(todo)} done, {len(todo)} to run with {args.jobs} jobs")
    if not todo:
        return 0
    lines = [shlex.join(r.command(denoise, args.threads)) for r in todo]
    if args.dry_run:
        print("\n".join(lines))
        return 0
    parallel = shutil.which("parallel")
    if not parallel:
        raise GridError("GNU parallel is not installed (Debian package 'parallel'; scripts/install-deps.sh)")
    state = root / ".sweep"
    state.mkdir(parents=True, exist_ok=True)
    jobs = state / "jobs.txt"
    jobs.write_text("\n".join(lines) + "\n")
    # --joblog records every job's exit value; failed runs are also read back from their cell directories.
    env = dict(os.environ, DENOISE=denoise)
    subprocess.run([parallel, "--will-cite", "-j", str(args.jobs), "--joblog", str(state / "joblog"),
                    "--line-buffer", "--arg-file", str(jobs)], env=env, check=False)
    failed = report_failures(root, runs)
    print(f"{len(runs)} runs: {failed} cell(s) not done" if failed else f"{len(runs)} runs: all done")
    return 1 if failed else 0


SLURM_TEMPLATE = """#!/bin/bash
# A Slurm job array for {grid}: one array task per run directory ({n} runs), written by
#   {argv}
# Submit with `sbatch {out}`. Each task runs bench/paper/run_cell.sh, which resumes a run from its checkpoint
# and skips measured cells, so resubmitting the array (or one task: sbatch --array=K {out}) continues the grid.
# {processes}
#SBATCH --job-name={name}
#SBATCH --array=0-{last}{throttle}
#SBATCH --cpus-per-task={cpus}
#SBATCH --mem={mem}
#SBATCH --time={time}
#SBATCH --output={logs}/slurm-%A_%a.out
{partition}{ranks}set -euo pipefail
export DENOISE={denoise}
{launch}
cells=(
{cells}
)
eval "${{cells[$SLURM_ARRAY_TASK_ID]}}"
"""


def cmd_slurm(args):
    root, runs = load_grid(args.grid, args.root, args.block, args.all)
    denoise = args.denoise or os.environ.get("DENOISE") or find_denoise(None)
    cpus = args.threads or max(r.threads for r in runs)
    out = Path(args.out)
    logs = root / ".sweep"
    text = SLURM_TEMPLATE.format(
        grid=args.grid, n=len(runs), argv=shlex.join(["bench/paper/sweep.py"] + sys.argv[1:]), out=out,
        name=args.job_name, last=len(runs) - 1, throttle=f"%{args.max_parallel}" if args.max_parallel else "",
        cpus=cpus, mem=args.mem, time=args.time, logs=logs,
        partition=f"#SBATCH --partition={args.partition}\n" if args.partition else "",
        processes=(f"Each run trains on {args.ranks} MPI processes, one per node with --cpus-per-task threads "
                   "(srun; train.batch_size must divide by them); eval, probe and visualize run on the first node."
                   if args.ranks > 1 else "Each run is one process with --cpus-per-task threads (--ranks N: one run over N nodes by MPI)."),
        ranks=f"#SBATCH --nodes={args.ranks}\n#SBATCH --ntasks-per-node=1\n" if args.ranks > 1 else "",
        launch=(f"export DENOISE_TRAIN_LAUNCH={shlex.quote(f'srun --ntasks={args.ranks} --mpi=pmix')}\n"
                if args.ranks > 1 else ""),
        denoise=shlex.quote(denoise),
        cells="\n".join("  " + shlex.quote(shlex.join(r.command(denoise, cpus))) for r in runs))
    out.write_text(text)
    out.chmod(0o755)
    logs.mkdir(parents=True, exist_ok=True)
    print(f"wrote {out}: {len(runs)} array tasks, {cpus} cpus each; logs in {logs}")
    return 0


# The files of a run and of a done cell that the report reads: everything else (ckpt/, replay/, the mp4) stays.
ARCHIVED_RUN_FILES = ["config.toml", "metrics.jsonl"]
ARCHIVED_CELL_FILES = ["done", "eval.json", "probe.json", "config.toml", "visualize/episode-000.png"]


def cmd_archive(args):
    root, runs = load_grid(args.grid, args.root, args.block, args.all)
    to = Path(args.to).resolve()
    if to == root:
        raise GridError(f"--to {args.to} is the runs' own root")
    copied = 0
    for r in runs:
        dest = to / r.path.relative_to(root)
        # A failure is archived too (its `failed` file), so the report from the archive names it.
        for s in r.steps:
            if r.status(s).startswith("failed"):
                (dest / f"cell-{s}").mkdir(parents=True, exist_ok=True)
                shutil.copyfile(r.cell_dir(s) / "failed", dest / f"cell-{s}" / "failed")
        cells = [s for s in r.steps if r.status(s) == "done"]
        if not cells:
            continue
        # A run's files are copied whole and together, so an archive's metrics always cover its cells.
        for name in ARCHIVED_RUN_FILES:
            if (r.path / name).exists():
                dest.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(r.path / name, dest / name)
        for s in cells:
            (dest / f"cell-{s}" / "failed").unlink(missing_ok=True)
            for name in ARCHIVED_CELL_FILES:
                src = r.cell_dir(s) / name
                if name.startswith("visualize/") and not src.exists():
                    src = r.cell_dir(s) / "visualize.none"  # a model-free run: run_cell.sh made no strip
                if not src.exists():
                    raise GridError(f"{r.cell_dir(s)} is done but has no {name}")
                (dest / src.relative_to(r.path)).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dest / src.relative_to(r.path))
            copied += 1
            print(f"archived {r.path.relative_to(root)} at {s} env steps")
    print(f"{copied} done cell(s) archived to {to}")
    return 0


# ---- the report ----

def mean_se(values):
    if not values:
        return None
    m = statistics.fmean(values)
    se = statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else float("nan")
    return m, se, len(values)


def fmt_mean_se(t):
    if t is None:
        return "-"
    m, se, n = t
    return f"{m:.1f} ± {se:.1f} ({n})" if n > 1 else f"{m:.1f} (1 seed)"


def fmt_r2(v):
    return "n/a" if v is None else f"{v:.2f}"


def last_kl(metrics_path, steps, count=5):
    """Mean of the last `count` logged kl_x and kl_y at or before `steps` (None when never logged)."""
    seen = {"train/loss/kl_x": [], "train/loss/kl_y": []}
    try:
        with open(metrics_path) as f:
            for line in f:
                try:
                    d = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if d.get("env_steps", 0) > steps:
                    continue
                for k in seen:
                    if k in d:
                        seen[k].append(d[k])
    except OSError:
        pass
    return tuple(statistics.fmean(v[-count:]) if v else None for v in seen.values())


def action_repeat(cell):
    """The resolved env.action_repeat of a measured cell (its config.toml), or None."""
    try:
        with open(cell / "config.toml", "rb") as f:
            return tomllib.load(f).get("env", {}).get("action_repeat")
    except (OSError, tomllib.TOMLDecodeError):
        return None


def probe_r2(probe, latent, target):
    cell = (probe.get("r2", {}).get(latent) or {}).get(target)
    return cell["mean"] if cell else None


def cmd_report(args):
    root, runs = load_grid(args.grid, args.root, args.block, args.all)
    denoise = find_denoise(args.denoise)
    out = Path(args.out)
    img = out / "results"
    img.mkdir(parents=True, exist_ok=True)
    results = {}  # (path, steps) -> dict
    for r in runs:
        for s in r.steps:
            if r.status(s) != "done":
                continue
            cell = r.cell_dir(s)
            ev = json.loads((cell / "eval.json").read_text())
            pr = json.loads((cell / "probe.json").read_text())
            kl_x, kl_y = last_kl(r.path / "metrics.jsonl", s)
            results[(r.path, s)] = {"eval": ev, "probe": pr, "kl_x": kl_x, "kl_y": kl_y, "ar": action_repeat(cell)}
    labels = list(dict.fromkeys(r.label for r in runs))
    envs = list(dict.fromkeys(r.env for r in runs))
    variants = [v for v in reversed(VARIANTS) if any(split_env(e)[1] == v for e in envs)]
    all_steps = sorted({s for r in runs for s in r.steps})
    rel = (lambda p: os.path.relpath(p, out))
    shown_root = os.path.relpath(root) if root.is_relative_to(Path.cwd()) else str(root)
    md = ["# The comparison grid: results", "",
          f"Written by `bench/paper/sweep.py report {args.grid}` from the run directories under `{shown_root}`; "
          f"{len(results)} of {sum(len(r.steps) for r in runs)} cells done. Each return is the mean over "
          f"{runs[0].eval_episodes} test episodes (`denoise eval --seed 1`) of a run's final checkpoint; a table "
          "cell is the mean ± standard error over seeds (the number of seeds in brackets). The random policy plays "
          "the same episodes. Per variant, each seed's returns are averaged over the variant's tasks first (as "
          "the paper's Table 1 averages its 3 tasks), over the seeds that finished every task.", ""]
    for steps in all_steps:
        md += [f"## Final return at {steps} env steps", "",
               "| env | " + " | ".join(labels) + " | random policy |", "|---" * (len(labels) + 2) + "|"]
        for env in envs:
            row, rand = [], {}
            for lab in labels:
                vals = []
                for r in runs:
                    if r.env == env and r.label == lab and (r.path, steps) in results:
                        ev = results[(r.path, steps)]["eval"]
                        vals.append(ev["return_mean"])
                        if "random_mean" in ev:
                            rand.setdefault(results[(r.path, steps)]["ar"], []).append(ev["random_mean"])
                row.append(fmt_mean_se(mean_se(vals)))
            # Runs of an env with one action repeat play the same test episodes, so their random-policy returns
            # agree; the random policy repeats its actions as the run does (CURL and PI-SAC 4, the others 2).
            if len(rand) > 1:
                random_cell = ", ".join(f"{statistics.fmean(v):.1f} (action repeat {ar})"
                                        for ar, v in sorted(rand.items(), key=lambda kv: kv[0] or 0))
            else:
                random_cell = f"{statistics.fmean(next(iter(rand.values()))):.1f}" if rand else "-"
            md.append(f"| {env} | " + " | ".join(row) + f" | {random_cell} |")
        md += ["", "| variant (mean over its tasks) | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
        for v in variants:
            tasks = [e for e in envs if split_env(e)[1] == v]
            row = []
            for lab in labels:
                per_seed = {}
                for r in runs:
                    if r.env in tasks and r.label == lab and (r.path, steps) in results:
                        per_seed.setdefault(r.seed, {})[r.env] = results[(r.path, steps)]["eval"]["return_mean"]
                complete = [statistics.fmean(d.values()) for d in per_seed.values() if len(d) == len(tasks)]
                row.append(fmt_mean_se(mean_se(complete)))
            md.append(f"| {VARIANT_TITLES[v]} ({len(tasks)} task{'s' if len(tasks) > 1 else ''}) | " +
                      " | ".join(row) + " |")
        md.append("")
    md += ["## Probe: what the signal and noise latents hold", "",
           f"Held-out R² of a ridge probe (`denoise probe --episodes {runs[0].probe_episodes} --seed 2718`) from the signal latent (x; "
           "TIA's task latent; Dreamer's only latent) and the noise latent (y; TIA's distractor latent) to the true "
           "agent state and to the distractor's state (n/a on noiseless envs, and for Dreamer's absent y). For the "
           "model-free methods (CURL, DBC, PI-SAC) x is the critic encoder's features and there is no y. kl_x and "
           "kl_y are the mean of the last 5 logged KL terms of training.", "",
           "| env | method | seed | steps | return (random) | x: agent | x: noise | y: agent | y: noise | kl_x | kl_y |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        for s in r.steps:
            res = results.get((r.path, s))
            if res is None:
                continue
            ev, pr = res["eval"], res["probe"]
            has_y = r.method != "dreamer" and r.method not in MODEL_FREE
            rand = f" ({ev['random_mean']:.1f})" if "random_mean" in ev else ""
            kl = [("-" if k is None else f"{k:.2f}") for k in (res["kl_x"], res["kl_y"] if has_y else None)]
            md.append(f"| {r.env} | {r.label} | {r.seed} | {s} | {ev['return_mean']:.1f} ± {ev['return_std']:.1f}{rand} | "
                      f"{fmt_r2(probe_r2(pr, 'x', 'agent_state'))} | {fmt_r2(probe_r2(pr, 'x', 'noise_state'))} | "
                      f"{fmt_r2(probe_r2(pr, 'y', 'agent_state') if has_y else None)} | "
                      f"{fmt_r2(probe_r2(pr, 'y', 'noise_state') if has_y else None)} | {kl[0]} | {kl[1]} |")
    md += ["", "## Learning curves", "",
           "`denoise plot` of every run of an env, the methods and seeds overlaid (test return at each test round "
           "of training, and the loss terms).", ""]
    for env in envs:
        env_runs = [r for r in runs if r.env == env and (r.path / "metrics.jsonl").exists()]
        if not env_runs:
            continue
        png = img / f"curves-{env}.png"
        cmd = [denoise, "plot", "--out", str(png), "--width", "1000", "--height", "700"]
        for r in env_runs:
            cmd += ["--run", str(r.path), "--label", f"{r.label} s{r.seed}"]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        md += [f"![{env}]({rel(png)})", ""]
    md += ["## What the models see", "",
           "`denoise visualize --episodes 1 --seed 5` of one run per method and variant (the first env and seed of "
           "the grid that finished): observation | reconstruction | the family's signal and noise decodes (TIA: "
           "task, distractor, mask).", ""]
    for v in variants:
        for lab in labels:
            done = [(r, s) for r in runs for s in r.steps
                    if r.label == lab and split_env(r.env)[1] == v and (r.path, s) in results
                    and (r.cell_dir(s) / "visualize" / "episode-000.png").exists()]  # model-free: none
            if not done:
                continue
            r, s = done[0]
            png = img / f"visualize-{v}-{lab}.png"
            shutil.copyfile(r.cell_dir(s) / "visualize" / "episode-000.png", png)
            md += [f"**{VARIANT_TITLES[v]}, {lab}** ({r.env}, seed {r.seed}, {s} env steps)", "",
                   f"![{v} {lab}]({rel(png)})", ""]
    pending = [(r, s, r.status(s)) for r in runs for s in r.steps if r.status(s) != "done"]
    if pending:
        md += ["## Cells not done", "", "| run | steps | status |", "|---|---|---|"]
        md += [f"| {r.path.relative_to(root)} | {s} | {st} |" for r, s, st in pending]
        md.append("")
    (out / "RESULTS.md").write_text("\n".join(md))
    print(f"wrote {out / 'RESULTS.md'}: {len(results)} cells done, {len(pending)} not done")
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp):
        sp.add_argument("grid", help="grid file (bench/paper/grid.toml)")
        sp.add_argument("--root", help="directory of the run directories (default: the grid's root)")
        sp.add_argument("--block", action="append", default=[], help="only this block (repeatable; "
                        "selects a disabled block too)")
        sp.add_argument("--all", action="store_true", help="include the blocks with enabled = false")
        return sp

    common(sub.add_parser("list", help="the runs and the status of their cells"))
    sp = common(sub.add_parser("run", help="run the grid locally through GNU parallel"))
    sp.add_argument("-j", "--jobs", type=int, default=1, help="runs at once")
    sp.add_argument("--threads", type=int, help="worker threads per run (default: the grid's)")
    sp.add_argument("--denoise", help="the denoise CLI (default: $DENOISE, build/bin/denoise, the PATH)")
    sp.add_argument("--dry-run", action="store_true", help="print the commands instead of running them")
    sp = common(sub.add_parser("slurm", help="write a Slurm job array for the grid"))
    sp.add_argument("--out", required=True, help="the sbatch script to write")
    sp.add_argument("--threads", type=int, help="cpus per task and worker threads per run (default: the grid's)")
    sp.add_argument("--denoise", help="the denoise CLI on the cluster (default: as for run)")
    sp.add_argument("--time", default="48:00:00", help="time limit of each task")
    sp.add_argument("--mem", default="8G", help="memory of each task")
    sp.add_argument("--partition", help="Slurm partition")
    sp.add_argument("--max-parallel", type=int, help="tasks running at once (the array's %%N throttle)")
    sp.add_argument("--job-name", default="denoise-grid")
    sp.add_argument("--ranks", type=int, default=1,
                    help="MPI processes per run (one per node, through srun; default 1: one process)")
    sp = common(sub.add_parser("archive", help="copy the done cells' small files (no checkpoints) to a tree"))
    sp.add_argument("--to", required=True, help="the archive's root (the project's: bench/paper/runs)")
    sp = common(sub.add_parser("report", help="write RESULTS.md and its PNGs from the run directories"))
    sp.add_argument("--out", default=str(HERE), help="directory of RESULTS.md (default: bench/paper)")
    sp.add_argument("--denoise", help="the denoise CLI (for denoise plot)")
    args = p.parse_args(argv)
    if getattr(args, "jobs", 1) < 1 or (getattr(args, "threads", None) or 1) < 1:
        p.error("-j and --threads must be at least 1")
    try:
        return {"list": cmd_list, "run": cmd_run, "slurm": cmd_slurm, "archive": cmd_archive,
                "report": cmd_report}[args.command](args)
    except GridError as e:
        print(f"sweep.py: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
