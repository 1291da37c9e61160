#!/usr/bin/env bash
# Builds the libFuzzer targets with Debian's clang (ASan + UBSan, no recovery) and runs each for a time
# budget on a seed corpus made from real files the project writes (a debug training run's checkpoint,
# replay episode and config). Prints the executions, and exits 1 on any crash, leak or sanitizer report
# (the input is kept in OUT/<target>/crash-*).
#   tests/fuzz/run_fuzz.sh [MINUTES_PER_TARGET] [OUT]     (after cmake --build build: links its static libs)
set -euo pipefail
minutes=${1:-10}
src=$(cd "$(dirname "$0")/../.." && pwd)
out=$(realpath -m "${2:-$src/build/fuzz}")
lib=$src/build/lib/static
command -v clang++ > /dev/null || { echo "clang++ is absent (Debian clang, libclang-rt-14-dev)"; exit 77; }
[ -f "$lib/libdn_train.a" ] || { echo "build first: cmake --preset default && cmake --build build"; exit 2; }
mkdir -p "$out"
flags=(-std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -I"$src/lib" -I"$src/include"
       -I"$src/build/include" -I/usr/include/eigen3)
libs=(-Wl,--start-group "$lib/libdn_train.a" "$lib/libdn_model.a" "$lib/libdn_nn.a" "$lib/libdn_envs.a"
      "$lib/libdn_render.a" "$lib/libdn_analysis.a" -Wl,--end-group -fopenmp)
echo "building the targets into $out"
clang++ "${flags[@]}" "$src/tests/fuzz/safetensors_fuzz.cpp" "$src/lib/nn/safetensors.cpp" "$src/lib/nn/tensor.cpp" \
  -o "$out/safetensors_fuzz"
clang++ "${flags[@]}" "$src/tests/fuzz/config_fuzz.cpp" "$src/lib/train/config.cpp" "${libs[@]}" -o "$out/config_fuzz"

# Seed corpora: the files of a short debug run.
run=$out/seed_run
[ -d "$run/ckpt" ] || "$src/build/bin/denoise" train --env reacher_easy --preset debug --steps 1200 --seed 1 \
  --threads 1 --set train.episode_length=100 --out "$run" > "$out/seed_run.log" 2>&1
latest=$run/ckpt/$(cat "$run/ckpt/latest")
mkdir -p "$out/safetensors_corpus" "$out/config_corpus"
cp "$latest/model.safetensors" "$out/safetensors_corpus/model"
cp "$latest/optim.safetensors" "$out/safetensors_corpus/optim"
cp "$run/replay/episode-000000.safetensors" "$out/safetensors_corpus/episode"
cp "$latest/config.toml" "$out/config_corpus/config"
printf 'model.kl.beta_y=0.5\ntrain.batch_size=8\nenv.id=cheetah_run_video_background\nmodel.kind=tia\n' \
  > "$out/config_corpus/sets"

status=0
for t in safetensors config; do
  mkdir -p "$out/$t"
  echo "== $t: $minutes min"
  set +e
  (cd "$out/$t" && "$out/${t}_fuzz" -max_total_time=$((minutes * 60)) -rss_limit_mb=2048 -max_len=1048576 \
     -print_final_stats=1 "$out/${t}_corpus" > "$out/$t/fuzz.log" 2>&1)
  rc=$?
  set -e
  grep -E "^Done|stat::number_of_executed_units" "$out/$t/fuzz.log" | tail -n 2
  if [ $rc -ne 0 ]; then
    echo "$t: FAILED ($rc), see $out/$t/fuzz.log"; grep -E "ERROR|SUMMARY" "$out/$t/fuzz.log" | head -n 5
    status=1
  fi
done
exit $status
