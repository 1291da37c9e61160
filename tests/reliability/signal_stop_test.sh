#!/usr/bin/env bash
# Stop by signal under fire: a pixel training (CURL, quick sizes, 2 threads) gets SIGTERM every few
# milliseconds from the moment its updates run until it exits. Every one of them runs the CLI's handler;
# none may run inside a oneDNN kernel (lib/nn/signal_hold.h: Debian's oneDNN points rsp into the heap there,
# and before the hold a single SIGTERM aborted `denoise train` in glibc's heap checks about one time in
# five). The run must finish its episode, checkpoint, say so and exit 0, and the checkpoint must load.
# Usage: signal_stop_test.sh DENOISE
set -euo pipefail
denoise=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "signal_stop_test: $*"; cat "$work/train.log" 2> /dev/null | tail -20; exit 1; }

# Episodes of 400 env steps with a round of 10 updates every 100: the storm starts when the first round of
# an episode has logged, so the episode's other three rounds (30 updates) run under it. The quick sizes
# with the official 32 conv filters (quick's before 0.9.1, under which the crash was seen): the debug sizes'
# products are too small (the old build survived 4 of 4 storms at debug sizes, and
# aborted in 2 of 2 at quick sizes within ~100 signals; the fixed one took ~1200-1800 and stopped cleanly).
"$denoise" train --env reacher_easy --model curl --preset "${PRESET:-quick}" --steps 100000 --seed 4 \
  --threads "${THREADS:-2}" --set policy.pixel.conv_filters=32 --set train.episode_length=400 --set train.prefill_steps=400 --set train.interval=100 \
  --set train.iterations="${UPDATES:-10}" --set test.interval=100000 --set test.episodes=1 \
  --out "$work/run" > "$work/train.log" 2>&1 &
pid=$!
# Wait for the first update metrics (training has begun: products run in every step).
for _ in $(seq 600); do
  grep -q '"train/' "$work/run/metrics.jsonl" 2> /dev/null && break
  kill -0 $pid 2> /dev/null || fail "the training ended before its first update"
  sleep 0.1
done
grep -q '"train/' "$work/run/metrics.jsonl" || fail "no update within 60 s"
sent=0 start=$SECONDS
while kill -TERM $pid 2> /dev/null; do
  sent=$((sent + 1))
  [ $((SECONDS - start)) -lt 300 ] || { kill -9 $pid; fail "still running 300 s into the storm (a hang)"; }
  sleep 0.002
done
status=0
wait $pid || status=$?
stopped=0
grep -q "stopped at .* env steps with a checkpoint" "$work/train.log" && stopped=1
# 143 (SIGTERM's default action) is a clean stop too when the run said it stopped: the CLI restores the
# default handler once the training call returns, and the storm's last signal can land after that. A
# corrupted heap shows as 134 (abort), 139 (segfault) or a hang.
[ $status -eq 0 ] || { [ $status -eq 143 ] && [ $stopped -eq 1 ]; } ||
  fail "exit status $status after $sent SIGTERMs (expected a clean stop)"
[ $stopped -eq 1 ] || fail "no stop message"
[ $sent -ge 100 ] || fail "only $sent SIGTERMs reached the run before it stopped; the storm proves nothing"
step=$(sed -n 's/.*stopped at \([0-9]*\) env steps.*/\1/p' "$work/train.log")
[ "$(cat "$work/run/ckpt/latest")" = "$step" ] || fail "ckpt/latest is not the stopping step $step"
"$denoise" eval --run "$work/run" --episodes 1 --seed 1 > "$work/eval.log" 2>&1 || { cat "$work/eval.log"; fail "the checkpoint does not load"; }
echo "signal_stop_test: stopped cleanly at $step env steps after $sent SIGTERMs"
