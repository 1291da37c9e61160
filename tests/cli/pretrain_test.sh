#!/bin/sh
# The contrastive encoder through the CLI, as a user runs it (debug sizes): denoise pretrain writes an
# encoder run, denoise regress --encoder fine-tunes it (and --scratch --like takes its architecture), and a
# second pretrain into the same directory is refused with the run intact.
#   pretrain_test.sh DENOISE WORKDIR
set -eu
denoise=$1
work=$2/pretrain_cli
rm -rf "$work"
mkdir -p "$work"
fail() { echo "FAILED: $*"; exit 1; }
run=$work/encoder
"$denoise" pretrain --env reacher_easy --preset debug --samples 64 --batch 16 --steps 20 --log-every 10 --seed 2 \
  --out "$run" > "$work/pretrain.txt" 2> "$work/pretrain.err" || { cat "$work/pretrain.err"; fail "pretrain"; }
grep -q "^      20 / 20  loss" "$work/pretrain.txt" || { cat "$work/pretrain.txt"; fail "no curve point at step 20"; }
[ -f "$run/encoder.safetensors" ] && [ -f "$run/pretrain.json" ] || fail "the encoder run's files are missing"
grep -q '"method": "align_uniform"' "$run/pretrain.json" || fail "pretrain.json: $(cat "$run/pretrain.json")"
sum=$(cksum < "$run/encoder.safetensors")
if "$denoise" pretrain --env reacher_easy --preset debug --samples 64 --batch 16 --steps 20 --out "$run" \
  > /dev/null 2> "$work/again.err"; then fail "a second pretrain into the run was accepted"; fi
grep -q "already holds an encoder run" "$work/again.err" || { cat "$work/again.err"; fail "unclear error"; }
[ "$(cksum < "$run/encoder.safetensors")" = "$sum" ] || fail "the refused call changed the encoder run"
"$denoise" regress --env reacher_easy --label-dims 2 --encoder "$run" --train-size 32 --test-size 16 --batch 8 \
  --steps 5 --eval-every 5 --json > "$work/regress.json" 2> "$work/regress.err" || { cat "$work/regress.err"; fail "regress --encoder"; }
grep -q '"fine_tuned": true' "$work/regress.json" || fail "regress did not fine-tune: $(cat "$work/regress.json")"
"$denoise" regress --env reacher_easy --label-dims 2 --scratch --like "$run" --train-size 32 --test-size 16 --batch 8 \
  --steps 5 --eval-every 5 --json > "$work/scratch.json" 2> "$work/scratch.err" || { cat "$work/scratch.err"; fail "regress --scratch --like"; }
grep -q '"fine_tuned": false' "$work/scratch.json" || fail "scratch: $(cat "$work/scratch.json")"
if "$denoise" pretrain --method simclr --out "$work/x" 2> "$work/method.err"; then fail "an unknown method was accepted"; fi
grep -q "simclr" "$work/method.err" || { cat "$work/method.err"; fail "unclear error for the method"; }
echo "pretrain_test: ok"
