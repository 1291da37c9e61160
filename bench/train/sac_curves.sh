#!/bin/sh
# The evidence of the learner-components issue: state-space SAC (`--model state`, its default preset) on
# reacher_easy, cheetah_run and walker_walk, and latent SAC (`--learner sac`) on Denoised MDP with the
# quick preset on reacher_easy, each 100k env steps and 100 test episodes (bench/train/learning_run.sh),
# then one table. Re-running continues or reuses finished runs (every run checkpoints).
#
#   bench/train/sac_curves.sh OUT state|latent|table [SEEDS]     (SEEDS default "1 2")
#   env: DENOISE (the CLI), STEPS (100000), THREADS (1 per run)
set -eu
[ $# -ge 2 ] || { echo "usage: $0 OUT state|latent|table [SEEDS]" >&2; exit 2; }
out=$1 what=$2 seeds=${3:-1 2}
here=$(dirname "$0")
export THREADS=${THREADS:-1}
mkdir -p "$out"
case $what in
  state)
    for env_id in reacher_easy cheetah_run walker_walk; do
      for seed in $seeds; do
        ENV=$env_id "$here/learning_run.sh" "$out/state_${env_id}_s$seed" "$seed" --model state > "$out/state_${env_id}_s$seed.log" 2>&1
      done
    done ;;
  latent)
    for seed in $seeds; do
      ENV=reacher_easy "$here/learning_run.sh" "$out/latent_reacher_easy_s$seed" "$seed" --learner sac > "$out/latent_reacher_easy_s$seed.log" 2>&1
    done ;;
  table) ;;
  *) echo "unknown part '$what'" >&2; exit 2 ;;
esac
# One line per finished run: eval over 100 episodes beside the random policy on the same episodes, and
# the wall time of its training (the last time/wall_s of metrics.jsonl, summed over resumes).
printf "| run | env steps | eval (100 episodes) | random | train wall |\n|---|---|---|---|---|\n"
for json in "$out"/*/eval100.json; do
  [ -f "$json" ] || continue
  run=$(dirname "$json")
  awk -v run="$(basename "$run")" '
    FILENAME ~ /eval100/ { if (match($0, /"return_mean": [-0-9.e+]*/)) m = substr($0, RSTART + 15, RLENGTH - 15)
                          if (match($0, /"return_std": [-0-9.e+]*/)) s = substr($0, RSTART + 14, RLENGTH - 14)
                          if (match($0, /"random_mean": [-0-9.e+]*/)) r = substr($0, RSTART + 15, RLENGTH - 15)
                          if (match($0, /"env_steps": [0-9]*/)) n = substr($0, RSTART + 13, RLENGTH - 13) }
    FILENAME ~ /metrics/ { if (match($0, /"time\/wall_s":[0-9.e+]*/)) w += substr($0, RSTART + 14, RLENGTH - 14) }
    END { printf "| %s | %d | %.1f +- %.1f | %.1f | %d:%02d |\n", run, n, m, s, r, w / 60, w % 60 }' "$json" "$run/metrics.jsonl"
done
