#!/usr/bin/env bash
# The PyTorch references (bench/torch/denoise_torch.py for the model and policy updates, tia_torch.py for
# TIA's, sac_torch.py for the latent and state SAC updates, pixel_torch.py for the CURL, DBC and PI-SAC updates;
# found by the CLI in share/denoise/torch beside bin/) compute our losses,
# gradient norms and updated parameters on the same case, for every network variant and SAC loss the configs
# reach. Skipped (exit 77) where Debian's python3-torch is absent: it is a yardstick, not a dependency.
# Usage: torch_reference_test.sh DENOISE
set -euo pipefail
denoise=$1
if ! /usr/bin/python3 -c 'import torch' 2>/dev/null; then
  echo "python3-torch is not installed: skipped"
  exit 77
fi
check() {
  echo "== $*"
  out=$("$denoise" bench train --threads 1 --batch 2 --chunk 6 "$@" --torch-check 2>&1) ||
    { echo "$out"; echo "mismatch with the PyTorch reference: $*"; exit 1; }
  echo "$out" | grep -E "FAIL|check:" || true
  echo "$out" | grep -q "denoise_torch check: losses, gradient norms and updated parameters agree" ||
    { echo "$out"; echo "mismatch with the PyTorch reference: $*"; exit 1; }
}
# TIA (--model tia, bench/torch/tia_torch.py): every loss term, the gradient norm and the parameters after the
# model update (the adversary's inner steps, the three groups' clips and Adams) and the policy update.
check_tia() {
  echo "== $*"
  out=$("$denoise" bench train --threads 1 --batch 2 --chunk 6 --model tia "$@" --torch-check 2>&1) ||
    { echo "$out"; echo "mismatch with the TIA reference: $*"; exit 1; }
  echo "$out" | grep -E "FAIL|check:|noise-level" || true
  echo "$out" | grep -q "tia_torch check: losses, gradient norms and updated parameters agree" ||
    { echo "$out"; echo "mismatch with the TIA reference: $*"; exit 1; }
}
# The SAC rows: one case per row, each must agree ($1: how many rows are given).
check_sac() {
  local n=$1
  shift
  echo "== $*"
  out=$("$denoise" bench train --threads 1 --batch 2 --chunk 6 "$@" --torch-check 2>&1) ||
    { echo "$out"; echo "mismatch with the SAC reference: $*"; exit 1; }
  echo "$out" | grep -E "FAIL|check:|max abs" || true
  [ "$(echo "$out" | grep -c "sac_torch check: losses, gradient norms and updated parameters agree")" = "$n" ] ||
    { echo "$out"; echo "mismatch with the SAC reference: $*"; exit 1; }
}
# The pixel baselines: one case per row (their window: 2 stacks, PI-SAC 5), each must agree ($1: how many rows).
check_pixel() {
  local n=$1
  shift
  echo "== $*"
  out=$("$denoise" bench train --threads 1 "$@" --torch-check 2>&1) ||
    { echo "$out"; echo "mismatch with the pixel reference: $*"; exit 1; }
  echo "$out" | grep -E "FAIL|check:|==|max abs|max rel|small gradient" || true
  [ "$(echo "$out" | grep -c "pixel_torch check: losses, gradient norms and updated parameters agree")" = "$n" ] ||
    { echo "$out"; echo "mismatch with the pixel reference: $*"; exit 1; }
}
check --preset debug
check --preset quick
check --preset quick --set model.cnn_activation=elu --set model.cnn_norm=channel --set policy.actor_entropy=0.01
check --preset quick --model dreamer
check --preset debug --set model.z.belief_size=8 --set model.z.state_size=3 --set model.kl.balance=0.8 \
  --set model.kl.beta_free_nats_x=0.25 --set model.reward_scale=10
# TIA: debug; quick (its mask decoders' half-gradient inputs, the per-group clips, the inner steps and the
# mask's channel order all show in its terms); the video nets; other weights, the KL gradient (free nats 0),
# and a clip and Adam epsilon at which the adversary's clip and the groups' gradient sizes show.
check_tia --preset debug
check_tia --preset quick
check_tia --preset quick --set model.cnn_activation=elu --set model.cnn_norm=channel
check_tia --preset debug --set model.tia.free_nats=0 --set model.tia.reward_opt_iters=3 --set model.tia.adversarial_scale=100 \
  --set model.tia.distractor_recon_scale=2 --set model.tia.kl_scale=0.5 --set model.tia.distractor_kl_scale=2 \
  --set model.reward_scale=3 --set model.tia.reward_lr=1e-3 --set model.grad_clip=0.05 --set model.adam_eps=1e-3
# Latent SAC (the official code's losses, scaled tanh-Normal actor, ELU) and state SAC (pytorch_sac's: clipped
# log std, ReLU, summed Q MSEs, the alpha loss on alpha; paper: orthogonal init, targets every 2 updates).
check_sac 2 --preset debug --rows latent_sac_update,state_sac_update
check_sac 1 --preset quick --model dreamer --rows latent_sac_update --set policy.sac.grad_clip=0.5 \
  --set policy.sac.init_alpha=0.3 --set policy.sac.official_target_logprob=false
check_sac 1 --preset debug --model tia --rows latent_sac_update  # rewards from TIA's task reward head
check_sac 1 --preset paper --rows state_sac_update
check_sac 1 --preset debug --rows state_sac_update --set policy.sac.actor=scaled --set policy.sac.activation=elu \
  --set policy.sac.q_loss=half --set policy.sac.alpha_loss=log_alpha --set policy.sac.official_target_logprob=true \
  --set policy.sac.init_alpha=2 --set policy.sac.target_update_interval=3
# CURL, DBC and PI-SAC (one whole update each: crops, critic, actor, alpha, targets, then the method's own step):
# debug; the quick networks (CURL 100 -> 84 crops, DBC and PI-SAC 84, 4 convs of 16, hidden 256) on 4 windows;
# CURL with the critic's learning rate 0 and DBC with the critic's and its encoder's 0 (their later steps then
# do not follow an Adam step of the encoder, and are compared as tightly as the critic's: PixelSac.chained in
# pixel_torch.py);
# CURL without the double contrastive step and another alpha; DBC with other loss weights and a visible weight
# decay; PI-SAC's CEB-only warm-up update with another beta.
check_pixel 3 --preset debug --batch 4 --rows curl_update,dbc_update,pisac_update
check_pixel 3 --preset quick --batch 4 --rows curl_update,dbc_update,pisac_update
check_pixel 1 --preset quick --batch 4 --rows curl_update --set policy.pixel.critic_lr=0
check_pixel 1 --preset quick --batch 8 --rows dbc_update --set policy.pixel.critic_lr=0 --set policy.dbc.encoder_lr=0
check_pixel 1 --preset debug --batch 6 --rows curl_update --set policy.curl.double_step=false --set policy.pixel.init_alpha=0.5 \
  --set policy.pixel.tau_encoder=0.3 --set policy.curl.encoder_lr=3e-3
check_pixel 1 --preset debug --batch 6 --rows dbc_update --set policy.dbc.bisim_coef=2 --set policy.dbc.decoder_weight_decay=0.05 \
  --set policy.pixel.critic_lr=3e-4 --set policy.discount=0.9
check_pixel 1 --preset debug --batch 6 --rows pisac_update --set policy.pisac.initial_feature_steps=1 --set policy.pisac.beta=0.5
# A broken reference is caught: a 1% change of the latent min std fails the check.
case=$(mktemp -d)
trap 'rm -rf "$case"' EXIT
"$denoise" bench train --preset debug --threads 1 --batch 2 --chunk 6 --write-case "$case/case.safetensors" 2>/dev/null
ref=$(dirname "$(readlink -f "$denoise")")/../share/denoise/torch/denoise_torch.py
sed 's/return mean, F.softplus(raw) + self.min_std$/return mean, F.softplus(raw) + self.min_std * 1.01/' "$ref" > "$case/bad.py"
if /usr/bin/python3 "$case/bad.py" check "$case/case.safetensors" > "$case/out" 2>&1; then
  cat "$case/out"; echo "the check passed a reference with another min std"; exit 1
fi
# ... and a broken SAC reference: the clipped actor's lower log std bound -5 moved by 1%.
"$denoise" bench train --preset debug --threads 1 --batch 2 --chunk 6 --rows state_sac_update \
  --write-case "$case/sac.safetensors" 2>/dev/null
mkdir "$case/badsac"
cp "$(dirname "$ref")/denoise_torch.py" "$case/badsac/"
sed 's/self.log_std_min, self.log_std_max = -5.0, 2.0/self.log_std_min, self.log_std_max = -5.05, 2.0/' \
  "$(dirname "$ref")/sac_torch.py" > "$case/badsac/sac_torch.py"
cmp -s "$(dirname "$ref")/sac_torch.py" "$case/badsac/sac_torch.py" && { echo "the SAC sed did not apply"; exit 1; }
if /usr/bin/python3 "$case/badsac/sac_torch.py" check "$case/sac.safetensors" > "$case/out" 2>&1; then
  cat "$case/out"; echo "the SAC check passed a reference with another log std bound"; exit 1
fi
# ... and a broken TIA reference: the mask decoders' inputs with their full gradient.
"$denoise" bench train --preset quick --model tia --threads 1 --batch 2 --chunk 6 --write-case "$case/tia.safetensors" 2>/dev/null
mkdir "$case/badtia"
cp "$(dirname "$ref")/denoise_torch.py" "$case/badtia/"
sed 's/return x \* 0.5 + x.detach() \* 0.5$/return x/' "$(dirname "$ref")/tia_torch.py" > "$case/badtia/tia_torch.py"
cmp -s "$(dirname "$ref")/tia_torch.py" "$case/badtia/tia_torch.py" && { echo "the TIA sed did not apply"; exit 1; }
if /usr/bin/python3 "$case/badtia/tia_torch.py" check "$case/tia.safetensors" > "$case/out" 2>&1; then
  cat "$case/out"; echo "the TIA check passed a reference without the half-gradient decoder inputs"; exit 1
fi
# ... and broken pixel references: CURL without its second contrastive Adam, DBC's Huber scaled by 0.99, PI-SAC's
# smoothing term 0.5 instead of 0.6.
mkdir "$case/badpixel"
cp "$(dirname "$ref")/denoise_torch.py" "$case/badpixel/"
bad_pixel() {
  local row=$1 expr=$2
  shift 2
  "$denoise" bench train --preset debug --threads 1 --batch 4 --rows "$row" "$@" --write-case "$case/$row.safetensors" 2>/dev/null
  sed "$expr" "$(dirname "$ref")/pixel_torch.py" > "$case/badpixel/pixel_torch.py"
  cmp -s "$(dirname "$ref")/pixel_torch.py" "$case/badpixel/pixel_torch.py" && { echo "the $row sed did not apply"; exit 1; }
  if /usr/bin/python3 "$case/badpixel/pixel_torch.py" check "$case/$row.safetensors" > "$case/out" 2>&1; then
    cat "$case/out"; echo "the $row check passed a broken reference ($expr)"; exit 1
  fi
}
bad_pixel curl_update 's/        if self.double_step:/        if False:/'
bad_pixel dbc_update 's/    return c \* c \* 0.5 + (x - c) \* c$/    return (c * c * 0.5 + (x - c) * c) * 0.99/' \
  --set policy.pixel.critic_lr=0
bad_pixel pisac_update "s/self.beta, self.smoothing = c\['policy.pisac.beta'\], 0.6/self.beta, self.smoothing = c['policy.pisac.beta'], 0.5/"
echo "torch_reference_test: the PyTorch references agree on 5 model/policy, 4 TIA, 5 SAC and 11 pixel-baseline configurations and catch changed ones"
