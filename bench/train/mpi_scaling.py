#!/usr/bin/env python3
"""Data-parallel scaling on this machine, and a projection to a cluster (issue 24 item 4).

  python3 bench/train/mpi_scaling.py [--out runs/mpi_scaling] [--sizes quick,paper] [--denoise build/bin/denoise]

1. Real training rounds, 1 process x 2 threads against `mpirun -np 2` x 1 thread, on reacher_easy at each
   preset's sizes (the paper preset with --paper-iterations updates per round instead of 100, so a round
   takes a minute, not 15): updates/s, collection env steps/s, the round (1000 env steps of collection and
   one round of updates, at the preset's updates per round), and the gradient exchange per update.
2. `denoise bench train` at the paper sizes for the per-process batch of 1, 2, 4, 8 and 16 machines
   (ceil(50 / M) chunks x 50 steps, 2 threads): the compute of one update on one machine of the cluster.
3. The projection of a paper-scale run (1e6 env steps: 1e5 model and policy updates, 1e6 collected env
   steps, a test round of 10 episodes every 1e4 env steps) on M machines of 2 cores, one process of 2
   threads each, over a 10 Gbit/s ring all-reduce: per update the measured compute at ceil(50 / M) chunks
   plus, for each gradient exchange, 2 (M - 1) / M x bytes / 1.25 GB/s + 2 (M - 1) x 50 us; collection and
   test episodes divided over the machines' cores. Printed as a Markdown table (and written to OUT/report.md).
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time

MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1", "OMPI_MCA_btl": "self,vader,tcp",
           "OMPI_MCA_btl_tcp_if_include": "lo", "OMPI_MCA_oob_tcp_if_include": "lo"}
PAPER_UPDATES = 100_000   # 1e6 env steps / 1000 per round x 100 updates per round
PAPER_ENV_STEPS = 1_000_000
PAPER_TEST_ROUNDS, PAPER_TEST_EPISODES = 100, 10
LINK_BYTES_PER_S = 10e9 / 8  # 10 Gbit/s
LINK_LATENCY_S = 50e-6       # per ring step (TCP over 10 GbE)


def run(cmd, env=None):
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    start = time.monotonic()
    subprocess.run(cmd, check=True, env={**os.environ, **(env or {})}, stdout=subprocess.DEVNULL)
    return time.monotonic() - start


def read_metrics(run_dir):
    lines = [json.loads(l) for l in open(os.path.join(run_dir, "metrics.jsonl"))]
    split = [l for l in lines if "time/wall_s" in l][-1]
    train = [l for l in lines if "train/updates" in l]
    tests = [l for l in lines if "eval/episodes" in l]
    return split, train, tests


def training_round(args, size, processes):
    """One short run; the figures of its rounds."""
    out = os.path.join(args.out, f"{size}-{processes}x{2 // processes}")
    shutil.rmtree(out, ignore_errors=True)
    iterations = args.paper_iterations if size == "paper" else None
    cmd = [args.denoise, "train", "--env", "reacher_easy", "--preset", size, "--steps", str(args.steps), "--out", out,
           "--set", "train.prefill_steps=1000", "--set", "test.interval=1000000000", "--set", "test.episodes=2",
           "--set", "checkpoint.interval=1000000000", "--threads", str(2 // processes)]
    if iterations:
        cmd += ["--set", f"train.iterations={iterations}"]
    if processes == 1:
        cmd += ["--distributed", "none"]
    else:
        cmd = [args.mpiexec, "--oversubscribe", "-np", str(processes)] + cmd
    run(cmd, MPI_ENV if processes > 1 else None)
    split, train, tests = read_metrics(out)
    updates = train[-1]["train/updates"]
    rounds = len(train)
    per_round = updates / rounds
    full_round = 100 if size == "paper" else per_round  # the preset's updates per round
    collect_s = split["time/env_s"] + split["time/act_s"]
    update_s = split["time/model_update_s"] + split["time/policy_update_s"] + split["time/replay_s"]
    per_update = update_s / updates
    r = {"size": size, "processes": processes, "threads": 2 // processes, "updates": updates, "rounds": rounds,
         "updates_per_s": updates / update_s, "env_steps_per_s": split["env_steps"] / collect_s,
         "round_s": 1000 * collect_s / split["env_steps"] + full_round * per_update,
         # one test episode on one core (the 2 episodes ran on 2 workers or on the 2 ranks)
         "test_episode_s": split["time/test_s"] * 2 / max(1, sum(t["eval/episodes"] for t in tests)),
         "collect_s_per_env_step": collect_s / split["env_steps"]}
    if processes > 1:
        for side in ("model", "policy"):
            r[f"allreduce_ms_{side}"] = 1e3 * split[f"time/allreduce/{side}_s"] / updates
            r[f"allreduce_bytes_{side}"] = split[f"dist/allreduce_bytes/{side}"] / updates
            r[f"allreduce_calls_{side}"] = split[f"dist/allreduce_calls/{side}"] / updates
    return r


def update_compute(args, batch):
    """ms of one model update + one policy update at the paper sizes, batch x 50, 2 threads."""
    out = subprocess.run([args.denoise, "bench", "train", "--preset", "paper", "--batch", str(batch), "--chunk", "50",
                          "--threads", "2", "--repeats", str(args.repeats), "--json"], check=True, capture_output=True,
                         text=True).stdout
    rows = [json.loads(l) for l in out.splitlines() if l.startswith("{")]
    return sum(r["ms"] for r in rows if r["name"] in ("model_update", "policy_update")) / 1e3


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/mpi_scaling")
    p.add_argument("--denoise", default="build/bin/denoise")
    p.add_argument("--mpiexec", default="mpiexec")
    p.add_argument("--sizes", default="quick,paper")
    p.add_argument("--steps", type=int, default=6000, help="env steps of each measured run (a multiple of 2000)")
    p.add_argument("--paper-iterations", type=int, default=4)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--machines", default="1,2,4,8,16")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")

    lines = [f"CPU: {cpu}, {os.cpu_count()} cores. `python3 bench/train/mpi_scaling.py --sizes {args.sizes} "
             f"--steps {args.steps} --paper-iterations {args.paper_iterations}`", "",
             "| size | processes x threads | updates/s | collection env steps/s | round (s) | 2-rank / 1-rank round "
             "| all-reduce per update: model, policy (ms) | bytes per update: model, policy |",
             "|---|---|---|---|---|---|---|---|"]
    measured = {}
    for size in args.sizes.split(","):
        one, two = training_round(args, size, 1), training_round(args, size, 2)
        measured[size] = (one, two)
        for r in (one, two):
            ar = (f"{r['allreduce_ms_model']:.1f}, {r['allreduce_ms_policy']:.1f}" if r["processes"] > 1 else "-")
            by = (f"{r['allreduce_bytes_model'] / 1e6:.1f} MB, {r['allreduce_bytes_policy'] / 1e6:.2f} MB"
                  if r["processes"] > 1 else "-")
            ratio = f"{two['round_s'] / one['round_s']:.3f}" if r is two else ""
            lines.append(f"| {size} | {r['processes']} x {r['threads']} | {r['updates_per_s']:.3f} | "
                         f"{r['env_steps_per_s']:.0f} | {r['round_s']:.1f} | {ratio} | {ar} | {by} |")
        json.dump({"one": one, "two": two}, open(os.path.join(args.out, f"{size}.json"), "w"), indent=1)

    if "paper" in measured:
        one, two = measured["paper"]
        lines += ["", "Projection of a paper-scale run (1e6 env steps, 1e5 updates of 50 x 50) on M machines of 2 cores, "
                  "one process x 2 threads each, 10 Gbit/s ring all-reduce (50 us per ring step):", "",
                  "| machines | chunks per process | compute per update (s) | all-reduce per update (s) | "
                  "collection + tests (h) | wall time (h) | days |", "|---|---|---|---|---|---|---|"]
        for m in (int(x) for x in args.machines.split(",")):
            b = math.ceil(50 / m)
            compute = update_compute(args, b)
            exchange = 0.0
            if m > 1:
                for side in ("model", "policy"):
                    calls = two[f"allreduce_calls_{side}"]
                    per_call = two[f"allreduce_bytes_{side}"] / calls
                    exchange += calls * (2 * (m - 1) / m * per_call / LINK_BYTES_PER_S + 2 * (m - 1) * LINK_LATENCY_S)
            collect = PAPER_ENV_STEPS * one["collect_s_per_env_step"] / m
            tests = PAPER_TEST_ROUNDS * math.ceil(PAPER_TEST_EPISODES / (2 * m)) * one["test_episode_s"]
            hours = (PAPER_UPDATES * (compute + exchange) + collect + tests) / 3600
            lines.append(f"| {m} | {b} | {compute:.3f} | {exchange:.4f} | {(collect + tests) / 3600:.2f} | "
                         f"{hours:.1f} | {hours / 24:.2f} |")
    report = "\n".join(lines) + "\n"
    open(os.path.join(args.out, "report.md"), "w").write(report)
    print(report)


if __name__ == "__main__":
    main()
