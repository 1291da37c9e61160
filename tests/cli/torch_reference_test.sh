#!/usr/bin/env bash
# The PyTorch reference (bench/torch/denoise_torch.py, found by the CLI in share/denoise/torch beside bin/)
# computes our losses, gradient norms and updated parameters on the same case, for every network variant the
# configs reach. Skipped (exit 77) where Debian's python3-torch is absent: it is a yardstick, not a dependency.
# Usage: torch_reference_test.sh DENOISE
set -euo pipefail
denoise=$1
if ! /usr/bin/python3 -c 'import torch' 2>/dev/null; then
  echo "python3-torch is not installed: skipped"
  exit 77
fi
check() {
  echo "== $*"
  out=$("$denoise" bench train --threads 1 --batch 2 --chunk 6 "$@" --torch-check)
  echo "$out" | grep -E "FAIL|check:" || true
  echo "$out" | grep -q "denoise_torch check: losses, gradient norms and updated parameters agree" ||
    { echo "$out"; echo "mismatch with the PyTorch reference: $*"; exit 1; }
}
check --preset debug
check --preset quick
check --preset quick --set model.cnn_activation=elu --set model.cnn_norm=channel --set policy.actor_entropy=0.01
check --preset quick --model dreamer
check --preset debug --set model.z.belief_size=8 --set model.z.state_size=3 --set model.kl.balance=0.8 \
  --set model.kl.beta_free_nats_x=0.25 --set model.reward_scale=10
# A broken reference is caught: a 1% change of the latent min std fails the check.
case=$(mktemp -d)
trap 'rm -rf "$case"' EXIT
"$denoise" bench train --preset debug --threads 1 --batch 2 --chunk 6 --write-case "$case/case.safetensors" 2>/dev/null
ref=$(dirname "$(readlink -f "$denoise")")/../share/denoise/torch/denoise_torch.py
sed 's/return mean, F.softplus(raw) + self.min_std$/return mean, F.softplus(raw) + self.min_std * 1.01/' "$ref" > "$case/bad.py"
if /usr/bin/python3 "$case/bad.py" check "$case/case.safetensors" > "$case/out" 2>&1; then
  cat "$case/out"; echo "the check passed a reference with another min std"; exit 1
fi
echo "torch_reference_test: the PyTorch reference agrees on 5 configurations and catches a changed one"
