#!/bin/sh
# The learning run of issue 4: `quick` on reacher_easy for 100k env steps (about 50 minutes on 2 cores),
# then the eval-return curve, 100 test episodes of the final agent and, as the baseline, 100 episodes of
# the uniform random policy with the run's action repeat. Re-running continues or reuses the run.
#
#   bench/train/learning_run.sh RUN [SEED] [--set key=value ...]
#   env: DENOISE (the CLI, default build/bin/denoise), STEPS (100000), THREADS (2), ENV (reacher_easy)
set -eu
[ $# -ge 1 ] || { echo "usage: $0 RUN [SEED] [--set key=value ...]" >&2; exit 2; }
denoise=${DENOISE:-build/bin/denoise}
env_id=${ENV:-reacher_easy}
run=$1
shift
seed=1
if [ $# -gt 0 ] && [ "${1#-}" = "$1" ]; then
  seed=$1
  shift
fi

"$denoise" train --env "$env_id" --preset quick --steps "${STEPS:-100000}" --out "$run" --seed "$seed" \
  --threads "${THREADS:-2}" "$@"

echo "test rounds during training (env steps, mean return over test.episodes episodes):"
grep -o '"env_steps":[0-9.e+]*\|"eval/return_mean":[-0-9.e+]*' "$run/metrics.jsonl" |
  awk -F: '/env_steps/ { steps = $2 } /return_mean/ { printf "  %8d  %7.1f\n", steps, $2 }'

"$denoise" eval --run "$run" --episodes 100 --seed 1 --json --threads "${THREADS:-2}" > "$run/eval100.json"
grep -o '"return_mean": [-0-9.e+]*\|"return_std": [-0-9.e+]*' "$run/eval100.json" |
  awk '/mean/ { m = $2 } /std/ { s = $2 } END { printf "final agent: %.1f +- %.1f over 100 test episodes (eval --seed 1)\n", m, s }'

repeat=$(sed -n 's/^env.action_repeat = \([0-9]*\).*/\1/p' "$run/config.toml")
"$denoise" rollout --env "$env_id" --policy random --episodes 100 --seed 1 --no-video --action-repeat "$repeat" \
  --out "$run/random100" 2> /dev/null
grep -o '"return": [-0-9.e+]*' "$run/random100/returns.jsonl" |
  awk '{ s += $2; q += $2 * $2; n += 1 }
       END { m = s / n; printf "random policy (action repeat '"$repeat"'): %.1f +- %.1f over %d episodes\n", m, sqrt(q / n - m * m), n }'
