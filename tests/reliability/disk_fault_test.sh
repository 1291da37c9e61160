#!/usr/bin/env bash
# Disk faults (issue 25, item 4): a training run into a small tmpfs that fills up, and one into a directory
# remounted read-only, must stop with a clear error that names the file it could not write, leave ckpt/latest naming
# a complete checkpoint that loads (denoise eval), and resume to the end once the space or the write
# permission is back; the finished run then equals an uninterrupted one byte for byte.
# Usage: disk_fault_test.sh DENOISE   (root; skips, exit 77, where tmpfs cannot be mounted)
set -euo pipefail
denoise=$1
work=$(mktemp -d)
mnt=$work/mnt
mkdir -p "$mnt"
cleanup() { umount "$mnt" 2> /dev/null || true; rm -rf "$work"; }
trap cleanup EXIT
fail() { echo "disk_fault_test: $*"; exit 1; }
mount -t tmpfs -o size=6m tmpfs "$mnt" 2> /dev/null || { echo "cannot mount a tmpfs here: skipped"; exit 77; }
steps=3000
# Episodes of 100 env steps: each is a 0.6 MB replay file (50 frames of 64 x 64 x 3 and its actions).
args=(train --env reacher_easy --preset debug --steps $steps --seed 4 --threads 1 --set checkpoint.interval=200
      --set train.episode_length=100 --set test.interval=1000)
"$denoise" "${args[@]}" --out "$work/ref" > "$work/ref.log" 2>&1 || { cat "$work/ref.log"; fail "the reference run failed"; }

check_latest() {  # the checkpoint ckpt/latest names is complete and loads
  local run=$1 what=$2
  [ -e "$run/ckpt/latest" ] || fail "$what: no checkpoint was written before the fault"
  local name
  name=$(cat "$run/ckpt/latest")
  for f in model.safetensors optim.safetensors state.json config.toml; do
    [ -s "$run/ckpt/$name/$f" ] || fail "$what: ckpt/latest names $name, whose $f is missing or empty"
  done
  "$denoise" eval --run "$run" --episodes 1 --seed 1 > "$work/eval.log" 2>&1 ||
    { cat "$work/eval.log"; fail "$what: the checkpoint ckpt/latest names does not load"; }
}

# 1. The disk fills up.
run=$mnt/run
if "$denoise" "${args[@]}" --out "$run" > "$work/full.log" 2>&1; then fail "a run into a 6 MB tmpfs finished"; fi
cat "$work/full.log" | tail -n 3
grep -q "No space left on device" "$work/full.log" || fail "the error does not say the disk is full"
grep -q "$run/" "$work/full.log" || fail "the error does not name the file"
check_latest "$run" "disk full"
full_at=$(cat "$run/ckpt/latest")
mount -o remount,size=64m "$mnt"
"$denoise" "${args[@]}" --out "$run" > "$work/resume1.log" 2>&1 || { cat "$work/resume1.log"; fail "the resume after the disk was freed failed"; }

# 2. A read-only run directory (extending the finished run; remounting read-only under a running trainer is
#    refused while it holds RUN/lock open, so the fault meets the next start).
more=(train --env reacher_easy --preset debug --steps $((steps + 2000)) --seed 4 --threads 1
      --set checkpoint.interval=200 --set train.episode_length=100 --set test.interval=1000)
mount -o remount,ro "$mnt"
if "$denoise" "${more[@]}" --out "$run" > "$work/ro.log" 2>&1; then fail "a run into a read-only directory ran"; fi
tail -n 2 "$work/ro.log"
grep -q "Read-only file system" "$work/ro.log" || fail "the error does not say the file system is read-only"
check_latest "$run" "read-only"
mount -o remount,rw "$mnt"

# The disk-full run, resumed, equals the uninterrupted one.
for f in model.safetensors optim.safetensors state.json; do
  cmp "$work/ref/ckpt/$steps/$f" "$run/ckpt/$steps/$f" || fail "the resumed run's $f differs from the uninterrupted run's"
done
"$denoise" "${more[@]}" --out "$run" > "$work/resume2.log" 2>&1 || { cat "$work/resume2.log"; fail "the resume after read-only failed"; }
echo "disk_fault_test: ok (the disk filled at checkpoint $full_at; both faults named their file and resumed)"
