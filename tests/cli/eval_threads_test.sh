#!/usr/bin/env bash
# `denoise eval` plays its episodes on --threads workers; the returns must not depend on the count.
# Usage: eval_threads_test.sh DENOISE RUN   (RUN: a trained run directory, the example_run fixture)
set -euo pipefail
denoise=$1 run=$2
one=$("$denoise" eval --run "$run" --episodes 5 --seed 3 --json --threads 1)
three=$("$denoise" eval --run "$run" --episodes 5 --seed 3 --json --threads 3)
echo "threads 1: $one"
echo "threads 3: $three"
[ "$one" = "$three" ] || { echo "the returns differ with the thread count"; exit 1; }
# Five returns, in episode order; episode i depends on (seed, i) alone, so --episodes 4 is their head.
head=$("$denoise" eval --run "$run" --episodes 4 --seed 3 --json --threads 2)
returns() { sed -e 's/.*"returns": \[\([^]]*\)\].*/\1/'; }
random_returns() { sed -e 's/.*"random_returns": \[\([^]]*\)\].*/\1/'; }
[ "$(echo "$one" | returns | cut -d, -f1-4)" = "$(echo "$head" | returns)" ] ||
  { echo "episode order is not kept: $head"; exit 1; }
# The random-policy baseline plays the same env seeds: episode i's random return does not depend on the others.
[ "$(echo "$one" | random_returns | cut -d, -f1-4)" = "$(echo "$head" | random_returns)" ] ||
  { echo "the random baseline's episodes are not the same: $head"; exit 1; }
if echo "$("$denoise" eval --run "$run" --episodes 1 --json --no-random)" | grep -q random; then
  echo "--no-random still ran the baseline"; exit 1
fi
# Bad input names the option and fails.
if err=$("$denoise" eval --run "$run" --episodes 2 --threads 0 2>&1); then echo "--threads 0 accepted"; exit 1; fi
echo "$err" | grep -q -- "--threads" || { echo "the error does not name --threads: $err"; exit 1; }
echo "eval_threads_test: same returns at 1 and 3 threads, order kept"
