#!/usr/bin/env bash
# bench/paper/sweep.py on a tiny grid of debug-preset runs: the local run through GNU parallel trains and
# measures every cell, reports the failed one (an unknown config key) by name and exits non-zero; a re-run
# skips what is done; two step targets of one run extend it and measure each checkpoint; the report's tables
# hold the measured returns and probe values; the Slurm array has one task per run and its task body runs.
# Usage: sweep_test.sh DENOISE SOURCE_DIR   (skips, exit 77, without python3 3.11 or GNU parallel)
set -euo pipefail
denoise=$1 src=$2
sweep=$src/bench/paper/sweep.py
command -v parallel > /dev/null || { echo "GNU parallel is absent: skipped"; exit 77; }
python3 -c 'import tomllib' 2> /dev/null || { echo "python3 >= 3.11 is absent: skipped"; exit 77; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "sweep_test: $*"; exit 1; }

cat > "$work/grid.toml" << EOF
root = "$work/runs"
[defaults]
preset = "debug"
steps = [2000]
eval_episodes = 2
probe_episodes = 2
[[block]]
name = "two"
methods = ["denoised", "tia"]
envs = ["reacher_easy_video_background"]
seeds = [3]
[[block]]
name = "longer"
methods = ["denoised"]
envs = ["reacher_easy_video_background"]
seeds = [3]
steps = [1000]
[[block]]
name = "broken"
methods = ["dreamer"]
envs = ["reacher_easy"]
seeds = [1]
set = ["model.no_such_key=1"]
tag = "broken"
[[block]]
name = "model_free"
methods = ["curl"]
envs = ["reacher_easy_video_background"]
seeds = [3]
learner = "sac"
[[block]]
name = "off"
methods = ["dreamer"]
envs = ["cheetah_run"]
seeds = [1]
enabled = false
EOF

list=$(python3 "$sweep" list "$work/grid.toml")
echo "$list"
echo "$list" | grep -q "^4 runs under" || fail "expected 4 runs (blocks merged by run, the disabled one left out)"
# A model-free method is its own learner: the block's learner does not name or change its run.
echo "$list" | grep -q "reacher_easy_video_background/curl/seed3  \[2000: not started\]" ||
  fail "the CURL run should be named by its method alone"
echo "$list" | grep -q "denoised/seed3  \[1000: not started, 2000: not started\]" ||
  fail "the denoised run should carry both step targets"

set +e
out=$(python3 "$sweep" run "$work/grid.toml" -j 2 --denoise "$denoise" 2>&1)
rc=$?
set -e
echo "$out"
[ $rc -eq 1 ] || fail "a grid with a failed cell must exit 1, not $rc"
echo "$out" | grep -q "NOT DONE reacher_easy/dreamer-broken/seed1 at 2000 env steps: failed: train exited with 1: .*model.no_such_key" ||
  fail "the failed cell is not reported with its error"
run=$work/runs/reacher_easy_video_background/denoised/seed3
for s in 1000 2000; do
  [ -e "$run/cell-$s/done" ] || fail "cell $s of the denoised run is not done"
  grep -q "\"env_steps\": $s," "$run/cell-$s/eval.json" || fail "cell $s did not evaluate the checkpoint at $s"
  grep -q "\"env_steps\": $s," "$run/cell-$s/probe.json" || fail "cell $s did not probe the checkpoint at $s"
  [ -s "$run/cell-$s/visualize/episode-000.png" ] || fail "cell $s has no visualize strip"
done

# A re-run does not train again: the done cells are skipped, the broken one fails again.
set +e
again=$(python3 "$sweep" run "$work/grid.toml" -j 2 --denoise "$denoise" 2>&1)
set -e
echo "$again" | grep -q "^4 runs, 3 done, 1 to run" || fail "the re-run did not skip the done runs: $again"

# The report: the table cell of each done run is its eval.json's return_mean.
python3 "$sweep" report "$work/grid.toml" --out "$work/report" --denoise "$denoise"
md=$work/report/RESULTS.md
cat "$md"
mean=$(sed -n 's/.*"return_mean": \([-0-9.]*\).*/\1/p' "$run/cell-2000/eval.json")
want=$(printf '%.1f' "$mean")
grep -q "^| reacher_easy_video_background | $want (1 seed) |" "$md" || fail "the return table does not hold $want"
xa=$(sed -n 's/.*"x": {"agent_state": {"mean": \([-0-9.]*\).*/\1/p' "$run/cell-2000/probe.json")
grep -q "| reacher_easy_video_background | denoised | 3 | 2000 | .* | $(printf '%.2f' "$xa") |" "$md" ||
  fail "the probe table does not hold x's agent R^2 $xa"
grep -q "| reacher_easy/dreamer-broken/seed1 | 2000 | failed: train exited with 1" "$md" ||
  fail "the report does not list the failed cell"
# The model-free run: its encoder's R^2 in the x columns, no y, no KL terms, no strip (visualize.none).
crun=$work/runs/reacher_easy_video_background/curl/seed3
[ -e "$crun/cell-2000/visualize.none" ] || fail "the CURL cell should have no visualize strip"
grep -q '^model.kind = "curl"' "$crun/config.toml" && grep -q '^policy.kind = "curl"' "$crun/config.toml" ||
  fail "the CURL run did not train CURL's own learner"
cxa=$(sed -n 's/.*"x": {"agent_state": {"mean": \([-0-9.]*\).*/\1/p' "$crun/cell-2000/probe.json")
grep -q "| reacher_easy_video_background | curl | 3 | 2000 | .* | $(printf '%.2f' "$cxa") | [-0-9.]* | n/a | n/a | - | - |" "$md" ||
  fail "the probe table does not hold CURL's encoder R^2 $cxa with no y and no KL"
[ ! -e "$work/report/results/visualize-video_background-curl.png" ] || fail "a strip for the model-free run"
# Its random policy repeats actions 4 times, the world models' 2: the random column gives both.
r2=$(printf '%.1f' "$(sed -n 's/.*"random_mean": \([-0-9.]*\).*/\1/p' "$run/cell-2000/eval.json")")
r4=$(printf '%.1f' "$(sed -n 's/.*"random_mean": \([-0-9.]*\).*/\1/p' "$crun/cell-2000/eval.json")")
grep -q "^| reacher_easy_video_background | .* | $r2 (action repeat 2), $r4 (action repeat 4) |$" "$md" ||
  fail "the random column does not give $r2 at action repeat 2 and $r4 at 4"
for f in curves-reacher_easy_video_background.png visualize-video_background-denoised.png visualize-video_background-tia.png; do
  [ -s "$work/report/results/$f" ] || fail "the report has no $f"
done

# The archive holds the done cells' small files and no checkpoint or replay; the report made from it equals
# the report made from the runs (but for the line that names the root).
python3 "$sweep" archive "$work/grid.toml" --to "$work/archive" | tee "$work/archive.out"
grep -q "^4 done cell(s) archived" "$work/archive.out" || fail "the archive should hold the 4 done cells"
arun=$work/archive/reacher_easy_video_background/denoised/seed3
cmp "$run/cell-2000/eval.json" "$arun/cell-2000/eval.json" || fail "the archived eval.json differs"
cmp "$run/metrics.jsonl" "$arun/metrics.jsonl" || fail "the archived metrics.jsonl differs"
[ ! -e "$arun/ckpt" ] && [ ! -e "$arun/replay" ] || fail "the archive holds checkpoints or replay"
[ -e "$work/archive/reacher_easy/dreamer-broken/seed1/cell-2000/failed" ] || fail "the failure was not archived"
[ ! -e "$work/archive/reacher_easy/dreamer-broken/seed1/metrics.jsonl" ] || fail "the failed run's files were archived"
python3 "$sweep" report "$work/grid.toml" --root "$work/archive" --out "$work/report2" --denoise "$denoise"
diff <(sed 1,3d "$md") <(sed 1,3d "$work/report2/RESULTS.md") || fail "the report from the archive differs"
[ -s "$work/report2/results/curves-reacher_easy_video_background.png" ] || fail "no curves from the archive"

# Slurm: one array task per run; a task's body resumes its run (here: everything is done, so it skips).
python3 "$sweep" slurm "$work/grid.toml" --out "$work/grid.sbatch" --denoise "$denoise" --max-parallel 2
grep -q "^#SBATCH --array=0-3%2$" "$work/grid.sbatch" || fail "the array is not 0-3%2"
bash -n "$work/grid.sbatch"
task=$(SLURM_ARRAY_TASK_ID=0 bash "$work/grid.sbatch")
echo "$task" | grep -q "1000 env steps already done" || fail "array task 0 did not skip its done cells: $task"
# An MPI array: each run over 2 nodes, the train step launched by srun.
python3 "$sweep" slurm "$work/grid.toml" --out "$work/mpi.sbatch" --denoise "$denoise" --ranks 2
grep -q "^#SBATCH --nodes=2$" "$work/mpi.sbatch" || fail "no --nodes=2 in the MPI array"
grep -q "^export DENOISE_TRAIN_LAUNCH='srun --ntasks=2 --mpi=pmix'$" "$work/mpi.sbatch" || fail "no srun launcher"
bash -n "$work/mpi.sbatch"

# Bad grids are refused with the problem named.
printf '[[block]]\nname = "x"\nmethods = ["denoised"]\nenvs = ["reacher_easy"]\nseeds = [1]\nstep = 5\n' > "$work/bad.toml"
if err=$(python3 "$sweep" list "$work/bad.toml" 2>&1); then fail "an unknown key was accepted"; fi
echo "$err" | grep -q "unknown key(s) step" || fail "the error does not name the key: $err"
echo "sweep_test: ok"
