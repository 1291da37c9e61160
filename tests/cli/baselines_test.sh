#!/bin/sh
# The model-free pixel baselines through the CLI, as a user runs them (debug sizes): train, resume, eval and
# probe on the encoder's features.
#   baselines_test.sh DENOISE WORKDIR
set -eu
denoise=$1
work=$2/baselines_cli
rm -rf "$work"
mkdir -p "$work"
fail() { echo "FAILED: $*"; exit 1; }
for model in curl dbc pisac; do
  run=$work/$model
  "$denoise" train --model $model --preset debug --steps 1000 --threads 1 --out "$run" 2> "$run.train.log" ||
    { cat "$run.train.log"; fail "$model: train"; }
  # Resumed to 2000: the training rounds start once an episode is complete (1000 env steps).
  "$denoise" train --model $model --preset debug --steps 2000 --threads 1 --out "$run" 2> "$run.resume.log" ||
    { cat "$run.resume.log"; fail "$model: resume"; }
  grep -q "resuming" "$run.resume.log" || fail "$model: the second call did not resume"
  grep -q "\"train/policy/q_loss\"" "$run/metrics.jsonl" || fail "$model: no training round logged"
  "$denoise" eval --run "$run" --episodes 2 --threads 1 --json > "$run.eval.json" || fail "$model: eval"
  grep -q '"episodes": 2' "$run.eval.json" || fail "$model: eval json: $(cat "$run.eval.json")"
  "$denoise" probe --run "$run" --episodes 3 --split episodes > "$run.probe.txt" 2>&1 || { cat "$run.probe.txt"; fail "$model: probe"; }
  grep -q "^encoder (6)" "$run.probe.txt" || { cat "$run.probe.txt"; fail "$model: the probe has no encoder row"; }
  # A learner does not go with these models.
  if "$denoise" train --model $model --learner sac --preset debug --steps 1000 --out "$work/bad" 2> "$work/bad.log"; then
    fail "$model with --learner sac was accepted"
  fi
  grep -q "give no --learner" "$work/bad.log" || { cat "$work/bad.log"; fail "$model: unclear error"; }
done
echo "baselines_test: ok"
