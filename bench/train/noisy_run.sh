#!/bin/sh
# The protocol of issue 19 for one run on a noisy env: `quick` for 100k env steps, then 100 test episodes
# beside the random policy on the same episodes, the probe (held-out R^2 of the agent and the noise state
# from x and y) and a visualize strip, and the issue's thresholds checked. Re-running continues the run
# (it resumes from its checkpoint) and redoes the measurements.
#
#   bench/train/noisy_run.sh RUN [SEED] [--model dreamer] [--set key=value ...]
#   env: DENOISE (the CLI, default build/bin/denoise), STEPS (100000), THREADS (1), ENV
#        (reacher_easy_video_background)
# Writes RUN/eval100.json, RUN/probe.json and RUN/visualize/episode-000.png; prints one summary line.
set -eu
[ $# -ge 1 ] || { echo "usage: $0 RUN [SEED] [--model dreamer] [--set key=value ...]" >&2; exit 2; }
denoise=${DENOISE:-build/bin/denoise}
env_id=${ENV:-reacher_easy_video_background}
threads=${THREADS:-1}
run=$1
shift
seed=1
if [ $# -gt 0 ] && [ "${1#-}" = "$1" ]; then
  seed=$1
  shift
fi

"$denoise" train --env "$env_id" --preset quick --steps "${STEPS:-100000}" --out "$run" --seed "$seed" \
  --threads "$threads" "$@"
"$denoise" eval --run "$run" --episodes 100 --seed 1 --json --threads "$threads" > "$run/eval100.json"
"$denoise" probe --run "$run" --episodes 10 --seed 2718 --json > "$run/probe.json"
"$denoise" visualize --run "$run" --episodes 1 --seed 5 --out "$run/visualize" 2> /dev/null

# The summary: JSON members read with sed (no jq on a fresh machine).
number() { sed -n "s/.*\"$2\": \([-0-9.e+]*\).*/\1/p" "$1"; }
probe_x_agent=$(sed -n 's/.*"x": {"agent_state": {"mean": \([-0-9.e+]*\).*/\1/p' "$run/probe.json")
probe_x_noise=$(sed -n 's/.*"x": {"agent_state": {[^}]*}, "noise_state": {"mean": \([-0-9.e+]*\).*/\1/p' "$run/probe.json")
probe_y_agent=$(sed -n 's/.*"y": {"agent_state": {"mean": \([-0-9.e+]*\).*/\1/p' "$run/probe.json")
probe_y_noise=$(sed -n 's/.*"y": {"agent_state": {[^}]*}, "noise_state": {"mean": \([-0-9.e+]*\).*/\1/p' "$run/probe.json")
awk -v run="$run" -v m="$(number "$run/eval100.json" return_mean)" -v s="$(number "$run/eval100.json" return_std)" \
  -v rm="$(number "$run/eval100.json" random_mean)" -v xa="${probe_x_agent:-nan}" -v xn="${probe_x_noise:-nan}" \
  -v ya="${probe_y_agent:-n/a}" -v yn="${probe_y_noise:-n/a}" 'BEGIN {
    ok = (m >= 150 ? "eval>=150 ok" : "eval>=150 NO") ", " (xa >= 0.6 ? "x.agent>=0.6 ok" : "x.agent>=0.6 NO") ", " \
         (xn <= 0.2 ? "x.noise<=0.2 ok" : "x.noise<=0.2 NO") ", " (yn != "n/a" && yn >= 0.5 ? "y.noise>=0.5 ok" : "y.noise>=0.5 NO")
    printf "%s: eval %.1f +- %.1f (random %.1f on the same episodes); probe R^2 x agent %s noise %s, y agent %s noise %s; %s\n",
           run, m, s, rm, xa, xn, ya, yn, ok
  }'
