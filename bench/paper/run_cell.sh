#!/bin/sh
# One cell of a sweep: train a run (or resume it) to STEPS env steps, then measure it: DENOISE eval over
# EVAL test episodes beside the random policy on the same episodes, DENOISE probe, and one visualize strip.
# The measurements of each step target go to RUN/cell-STEPS/; RUN/cell-STEPS/done is written last, so a
# re-run skips a finished cell and a killed one resumes from the run's checkpoint. Several targets in one call
# (--steps 100000 --steps 300000) extend the same run in order. A failure writes RUN/cell-STEPS/failed (the
# step that failed and its exit code) and exits non-zero; every command's output is in RUN/cell.log.
#
#   bench/paper/run_cell.sh RUN --env ID --model M --steps N [--steps N2 ...] [--seed S] [--preset P]
#       [--learner L] [--threads T] [--eval-episodes E] [--probe-episodes P] [--set key=value ...]
#   env: DENOISE (the CLI; default build/bin/denoise); DENOISE_TRAIN_LAUNCH (a launcher for the train step
#        only, e.g. "mpirun -np 2" or "srun --mpi=pmix": one run over several processes)
set -eu
usage() {
  echo "usage: $0 RUN --env ID --model M --steps N [--steps N2 ...] [--seed S] [--preset P] [--learner L]" \
       "[--threads T] [--eval-episodes E] [--probe-episodes P] [--set key=value ...]" >&2
  exit 2
}
[ $# -ge 1 ] || usage
denoise=${DENOISE:-build/bin/denoise}
run=$1
shift
env_id="" model="" seed=1 preset=quick learner="" threads=1 eval_episodes=100 probe_episodes=10
steps_list="" sets=""
while [ $# -gt 0 ]; do
  [ $# -ge 2 ] || { echo "$0: $1 needs a value" >&2; usage; }
  case $1 in
    --env) env_id=$2 ;;
    --model) model=$2 ;;
    --seed) seed=$2 ;;
    --preset) preset=$2 ;;
    --learner) learner=$2 ;;
    --threads) threads=$2 ;;
    --eval-episodes) eval_episodes=$2 ;;
    --probe-episodes) probe_episodes=$2 ;;
    --steps) steps_list="$steps_list $2" ;;
    # key=value pairs hold no spaces (config values are numbers, names and booleans).
    --set) case $2 in *" "*) echo "$0: --set '$2' holds a space" >&2; exit 2 ;; esac; sets="$sets --set $2" ;;
    *) echo "$0: unknown option $1" >&2; usage ;;
  esac
  shift 2
done
[ -n "$env_id" ] && [ -n "$model" ] && [ -n "$steps_list" ] || usage

mkdir -p "$run"
log=$run/cell.log
# The steps of one target; $cell and $steps are the target's (set in the loop below).
started() {  # started NAME COMMAND...: the log's header line of a step
  name=$1
  shift
  echo "== $(date -u +%Y-%m-%dT%H:%M:%SZ) $name: $*" >> "$log"
}
failed() {  # failed NAME CODE: records the failure in the cell and stops
  printf '%s exited with %s: %s (see %s)\n' "$1" "$2" "$(tail -n 1 "$log" | cut -c1-240)" "$log" > "$cell/failed"
  echo "$run: FAILED at $steps env steps: $1 exited with $2 (see $log)" >&2
  exit 1
}
step() {  # step NAME COMMAND...: runs the command with its output in the log
  started "$@"
  shift
  "$@" >> "$log" 2>&1 || failed "$name" $?
}
measure() {  # measure NAME FILE COMMAND...: the command's output to FILE (written whole), diagnostics to the log
  file=$2
  label=$1
  shift 2
  started "$label" "$@"
  if "$@" > "$file.tmp" 2>> "$log"; then mv "$file.tmp" "$file"; else failed "$name" $?; fi
}
for steps in $steps_list; do
  cell=$run/cell-$steps
  if [ -e "$cell/done" ]; then
    echo "$run: $steps env steps already done"
    continue
  fi
  mkdir -p "$cell"
  rm -f "$cell/failed"
  # shellcheck disable=SC2086  # $sets splits into --set key=value words by design
  # No --learner: the model's own (backprop for the world models; CURL and DBC are their learners).
  step train ${DENOISE_TRAIN_LAUNCH:-} "$denoise" train --env "$env_id" --model "$model" ${learner:+--learner "$learner"} --preset "$preset" \
    --steps "$steps" --seed "$seed" --threads "$threads" --out "$run" $sets
  # A training stopped by a signal (SIGINT, SIGTERM, SIGUSR1) exits 0 with its checkpoint: not finished, so
  # not measured; a re-run resumes it.
  reached=$(cat "$run/ckpt/latest" 2> /dev/null || echo 0)
  if [ "$reached" -lt "$steps" ]; then
    echo "$run: training stopped at $reached of $steps env steps; run the cell again to resume" >&2
    exit 3
  fi
  # Measure the checkpoint of this target (the run may have been extended past it since).
  at=$run
  [ -d "$run/ckpt/$steps" ] && at=$run/ckpt/$steps
  measure eval "$cell/eval.json" "$denoise" eval --run "$at" --episodes "$eval_episodes" --seed 1 --json \
    --threads "$threads"
  measure probe "$cell/probe.json" "$denoise" probe --run "$at" --episodes "$probe_episodes" --seed 2718 --json
  # The model-free learners (state SAC, CURL, DBC, PI-SAC) have no decoder: nothing to visualize.
  if grep -Eq '^model\.kind = "(state|curl|dbc|pisac)"' "$run/config.toml"; then
    echo "no world model: no visualize strip" > "$cell/visualize.none"
  else
    step visualize "$denoise" visualize --run "$at" --episodes 1 --seed 5 --scale 2 --strip-rows 4 \
      --out "$cell/visualize"
  fi
  cp "$run/config.toml" "$cell/config.toml"
  date -u +%Y-%m-%dT%H:%M:%SZ > "$cell/done"
  echo "$run: $steps env steps done"
done
