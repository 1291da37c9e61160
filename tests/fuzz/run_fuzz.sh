#!/usr/bin/env bash
# Builds the libFuzzer targets with Debian's clang (ASan + UBSan, no recovery) and runs each for a time
# budget on a seed corpus made from real files the project writes (a debug training run's checkpoint,
# state.json, ckpt/latest, replay episode, config and visualize video; prefixes of opencv-doc's AVIs).
# Targets run JOBS at a time (default 2, one per core), each as one libFuzzer process. Prints each
# target's executions and exits 1 on any crash, hang (> 20 s an input), leak or sanitizer report (the
# input is kept in OUT/<target>/crash-*, leak-*, timeout-*).
#   tests/fuzz/run_fuzz.sh [MINUTES_PER_TARGET] [OUT] [TARGET ...]   (after cmake --build build: links its static libs)
#   targets: safetensors config checkpoint_state episode video (default all); env JOBS
set -euo pipefail
minutes=${1:-10}
src=$(cd "$(dirname "$0")/../.." && pwd)
out=$(realpath -m "${2:-$src/build/fuzz}")
shift $(($# < 2 ? $# : 2))
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(safetensors config checkpoint_state episode video)
jobs=${JOBS:-2}
lib=$src/build/lib/static
command -v clang++ > /dev/null || { echo "clang++ is absent (Debian clang, libclang-rt-14-dev)"; exit 77; }
[ -f "$lib/libdn_train.a" ] || { echo "build first: cmake --preset default && cmake --build build"; exit 2; }
mkdir -p "$out"
# -DNDEBUG as the product's Release build and Debian's toml++ library have it: header-only toml++ here
# would otherwise stop at its debug assertions, which its release code follows with a parse error
# (tests/fuzz/regressions/config-assert-brackets.toml: "[[[" is a clean DN_EFORMAT in the product).
flags=(-std=c++20 -g -O1 -DNDEBUG -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -I"$src/lib" -I"$src/include"
       -I"$src/build/include" -I"$src" -I/usr/include/eigen3 -I/usr/include/opencv4)
libs=(-Wl,--start-group "$lib/libdn_train.a" "$lib/libdn_model.a" "$lib/libdn_nn.a" "$lib/libdn_envs.a"
      "$lib/libdn_render.a" "$lib/libdn_analysis.a" -Wl,--end-group -fopenmp -lOSMesa -lode -ltomlplusplus -ldnnl
      -lopencv_videoio -lopencv_imgcodecs -lopencv_imgproc -lopencv_core)
build() {  # build TARGET SOURCES... [LIBS...]: the target's own .cpp and the library code it fuzzes, instrumented
  local t=$1
  shift
  echo "building $t"
  clang++ "${flags[@]}" "$src/tests/fuzz/${t}_fuzz.cpp" "$@" -o "$out/${t}_fuzz"
}
for t in "${targets[@]}"; do
  case $t in
    safetensors) build safetensors "$src/lib/nn/safetensors.cpp" "$src/lib/nn/tensor.cpp" ;;
    config) build config "$src/lib/train/config.cpp" "${libs[@]}" ;;
    checkpoint_state) build checkpoint_state "$src/lib/train/checkpoint.cpp" "${libs[@]}" ;;
    episode) build episode "$src/lib/train/checkpoint.cpp" "$src/lib/train/replay.cpp" "$src/lib/nn/safetensors.cpp" \
               "${libs[@]}" ;;
    video) build video "$src/envs/distractors/video_source.cpp" "${libs[@]}" ;;
    *) echo "unknown target $t (safetensors config checkpoint_state episode video)"; exit 2 ;;
  esac
done

# Seed corpora: the files of a short debug run, and of one visualize call on it.
run=$out/seed_run
[ -d "$run/ckpt" ] || "$src/build/bin/denoise" train --env reacher_easy --preset debug --steps 1200 --seed 1 \
  --threads 1 --set train.episode_length=100 --out "$run" > "$out/seed_run.log" 2>&1
[ -f "$out/seed_video/episode-000.mp4" ] || "$src/build/bin/denoise" visualize --run "$run" --episodes 1 --scale 1 \
  --strip-rows 2 --out "$out/seed_video" >> "$out/seed_run.log" 2>&1
name=$(cat "$run/ckpt/latest")
latest=$run/ckpt/$name
for t in "${targets[@]}"; do mkdir -p "$out/${t}_corpus"; done
corpus() { [ -d "$out/$1_corpus" ] && cp "$2" "$out/$1_corpus/$3" || true; }
corpus safetensors "$latest/model.safetensors" model
corpus safetensors "$latest/optim.safetensors" optim
corpus safetensors "$run/replay/episode-000000.safetensors" episode
corpus config "$latest/config.toml" config
corpus checkpoint_state "$latest/state.json" state
corpus episode "$run/replay/episode-000000.safetensors" episode
corpus video "$out/seed_video/episode-000.mp4" visualize.mp4
if [ -d "$out/config_corpus" ]; then
  printf 'model.kl.beta_y=0.5\ntrain.batch_size=8\nenv.id=cheetah_run_video_background\nmodel.kind=tia\n' \
    > "$out/config_corpus/sets"
fi
if [ -d "$out/checkpoint_state_corpus" ]; then  # latest, NUL, state.json
  { cat "$run/ckpt/latest"; printf '\0'; cat "$latest/state.json"; } > "$out/checkpoint_state_corpus/latest_and_state"
fi
if [ -d "$out/video_corpus" ]; then  # the first 64 KiB of each AVI the video background uses: header and first frames
  for f in /usr/share/doc/opencv-doc/examples/data/*.avi; do
    [ -f "$f" ] && head -c 65536 "$f" > "$out/video_corpus/$(basename "$f")"
  done
fi
# The inputs of crashes found before, so they are tried again first.
for t in "${targets[@]}"; do
  for f in "$src"/tests/fuzz/regressions/"$t"-*; do [ -f "$f" ] && cp "$f" "$out/${t}_corpus/"; done
done

fuzz() {  # fuzz TARGET: one libFuzzer process for the budget; its summary line, or FAILED
  local t=$1 rc=0
  mkdir -p "$out/$t"
  (cd "$out/$t" && "$out/${t}_fuzz" -max_total_time=$(awk "BEGIN{print int($minutes * 60)}") -timeout=20 -rss_limit_mb=2048 \
     -max_len=1048576 -print_final_stats=1 "$out/${t}_corpus" > "$out/$t/fuzz.log" 2>&1) || rc=$?
  local execs
  execs=$(grep -E "stat::number_of_executed_units" "$out/$t/fuzz.log" | awk '{print $2}')
  if [ $rc -ne 0 ]; then
    echo "$t: FAILED ($rc) after ${execs:-?} executions, see $out/$t/fuzz.log"
    grep -E "ERROR|SUMMARY" "$out/$t/fuzz.log" | head -n 5
    return 1
  fi
  echo "$t: $minutes min, ${execs:-?} executions, no finding"
}
echo "fuzzing ${targets[*]}: $minutes min each, $jobs at a time"
status=0
pids=()
for t in "${targets[@]}"; do
  fuzz "$t" &
  pids+=($!)
  if [ ${#pids[@]} -ge "$jobs" ]; then
    wait "${pids[0]}" || status=1
    pids=("${pids[@]:1}")
  fi
done
for p in "${pids[@]}"; do wait "$p" || status=1; done
exit $status
