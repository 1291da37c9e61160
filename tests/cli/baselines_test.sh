#!/bin/sh
# The model-free pixel baselines through the CLI, as a user runs them (debug sizes): train, resume, eval,
# probe on the encoder's features, and the joint-position regression on their stack encoders.
#   baselines_test.sh DENOISE WORKDIR SOURCE_DIR
set -eu
denoise=$1
work=$2/baselines_cli
source_dir=$3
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
  # No decoder: visualize says which learner it is, and run_cell.sh (the sweep's cell) measures the run
  # without a strip.
  if "$denoise" visualize --run "$run" --episodes 1 --out "$run.vis" > /dev/null 2> "$run.vis.err"; then
    fail "$model: visualize of a model-free run succeeded"
  fi
  grep -q "model.kind = $model, a model-free learner" "$run.vis.err" || { cat "$run.vis.err"; fail "$model: unclear visualize error"; }
  if [ $model = curl ]; then  # (--seed: the default train.seed this run was trained with)
    DENOISE=$denoise "$source_dir/bench/paper/run_cell.sh" "$run" --model $model --env reacher_easy --preset debug --seed 60912 \
      --steps 2000 --eval-episodes 2 --probe-episodes 3 > "$run.cell.log" 2>&1 || { cat "$run.cell.log"; fail "$model: run_cell.sh"; }
    [ -e "$run/cell-2000/done" ] && [ -e "$run/cell-2000/visualize.none" ] && [ -s "$run/cell-2000/eval.json" ] ||
      fail "$model: run_cell.sh did not measure the model-free cell"
  fi
  # The joint-position regression fine-tunes its stack encoder (3 frames; 1 is refused).
  "$denoise" regress --env reacher_easy --label-dims 2 --encoder "$run" --frames 3 --train-size 16 --test-size 8 \
    --batch 4 --steps 2 --eval-every 2 --json > "$run.regress.json" 2> "$run.regress.err" ||
    { cat "$run.regress.err"; fail "$model: regress --frames 3"; }
  grep -q '"fine_tuned": true' "$run.regress.json" && grep -q '"frames": 3' "$run.regress.json" ||
    fail "$model: regress json: $(cat "$run.regress.json")"
  if "$denoise" regress --env reacher_easy --label-dims 2 --encoder "$run" --train-size 16 --test-size 8 --batch 4 \
    --steps 2 > /dev/null 2> "$run.regress1.err"; then fail "$model: regress with single frames was accepted"; fi
  grep -q "stacks of 3 frames" "$run.regress1.err" || { cat "$run.regress1.err"; fail "$model: unclear regress error"; }
  # A learner does not go with these models.
  if "$denoise" train --model $model --learner sac --preset debug --steps 1000 --out "$work/bad" 2> "$work/bad.log"; then
    fail "$model with --learner sac was accepted"
  fi
  grep -q "give no --learner" "$work/bad.log" || { cat "$work/bad.log"; fail "$model: unclear error"; }
done
echo "baselines_test: ok"
