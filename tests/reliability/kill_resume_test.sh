#!/usr/bin/env bash
# Kill and resume (issue 25, item 3): a debug training run is SIGKILLed at 24 pseudo-random moments (during
# start-up and resume, training, test rounds and checkpoint writes: a checkpoint every 200 env steps) and
# resumed each time. After every kill, ckpt/latest must name a complete, readable checkpoint and no other
# checkpoint directory may be half-written; every resume must succeed; the finished run must equal, byte for
# byte, the same run made without interruption (weights, optimiser moments, counters and RNG states), and
# its metrics.jsonl must hold each logged step once.
# Usage: kill_resume_test.sh DENOISE [KILLS]
set -euo pipefail
denoise=$1
kills_wanted=${2:-24}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "kill_resume_test: $*"; exit 1; }
steps=8000
args=(train --env reacher_easy --preset debug --steps $steps --seed 3 --threads 1 --set checkpoint.interval=200
      --set train.episode_length=100 --set test.interval=1000)

"$denoise" "${args[@]}" --out "$work/ref" > "$work/ref.log" 2>&1 || { cat "$work/ref.log"; fail "the reference run failed"; }

# Every checkpoint directory (the one latest names above all) has its four files, parseable.
check_run() {
  local run=$1
  [ -e "$run/ckpt/latest" ] || return 0  # killed before the first checkpoint
  local name
  name=$(cat "$run/ckpt/latest")
  [ -d "$run/ckpt/$name" ] || fail "after kill $kills: ckpt/latest names '$name', which does not exist"
  for d in "$run"/ckpt/*/; do
    d=${d%/}
    case $d in *.tmp) continue ;; esac  # a write in progress: removed by the next save of that step
    for f in model.safetensors optim.safetensors state.json config.toml; do
      [ -s "$d/$f" ] || fail "after kill $kills: $d/$f is missing or empty"
    done
    python3 -c 'import json, sys; s = json.load(open(sys.argv[1])); assert s["format"] == "denoise-state-1"' \
      "$d/state.json" || fail "after kill $kills: $d/state.json does not parse"
  done
}

kills=0 attempt=0
while [ $kills -lt "$kills_wanted" ]; do
  attempt=$((attempt + 1))
  [ $attempt -le 200 ] || fail "the run finished after $kills kills; lower the delays"
  "$denoise" "${args[@]}" --out "$work/run" > "$work/attempt.log" 2>&1 &
  pid=$!
  # Delays from 0.05 to 1.25 s, the same sequence every time (a fixed LCG, not $RANDOM).
  delay=$(awk -v k=$attempt 'BEGIN { x = (k * 7919 + 104729) % 1000; printf "%.3f", 0.05 + 1.2 * x / 1000 }')
  sleep "$delay"
  if kill -9 $pid 2> /dev/null; then
    wait $pid 2> /dev/null || true
    kills=$((kills + 1))
    check_run "$work/run"
  else
    wait $pid || { cat "$work/attempt.log"; fail "resume attempt $attempt failed"; }
    fail "the run finished after $kills kills, before $kills_wanted; lower the delays"
  fi
done
"$denoise" "${args[@]}" --out "$work/run" > "$work/final.log" 2>&1 || { cat "$work/final.log"; fail "the last resume failed"; }
check_run "$work/run"
for f in model.safetensors optim.safetensors state.json; do
  cmp "$work/ref/ckpt/$steps/$f" "$work/run/ckpt/$steps/$f" ||
    fail "after $kills kills the finished run's $f differs from the uninterrupted run's"
done
python3 - "$work/ref/metrics.jsonl" "$work/run/metrics.jsonl" << 'PY' || fail "metrics.jsonl differs (above)"
import json, sys
def steps(path):
    rows = [json.loads(l) for l in open(path)]
    return [(r.get("env_steps"), tuple(sorted(k for k in r if not k.startswith("time/")))) for r in rows]
ref, run = steps(sys.argv[1]), steps(sys.argv[2])
if ref != run:
    print(f"the uninterrupted run logged {len(ref)} lines, the killed one {len(run)}")
    seen = set()
    for s in run:
        if s in seen:
            print("logged twice:", s[0])
            break
        seen.add(s)
    sys.exit(1)
PY
echo "kill_resume_test: ok ($kills kills in $attempt attempts; the finished run equals the uninterrupted one)"
