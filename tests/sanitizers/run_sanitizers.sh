#!/usr/bin/env bash
# The sanitizer suites of issue 25: builds the asan preset (AddressSanitizer + UndefinedBehaviorSanitizer,
# no recovery: the first report fails the test) and runs the whole ctest suite on it; builds the tsan preset
# (ThreadSanitizer, clang, LLVM OpenMP with its Archer tool so OpenMP barriers are seen) and runs the tests
# that use threads: the GEMM/OpenMP ops on 2 threads (nn_tests), one renderer per thread (render_test),
# eval workers and one agent shared by two threads through the C API (c_trainer_test, cli_eval_threads).
# Prints each phase's wall time; exits non-zero on any failure or report.
#   tests/sanitizers/run_sanitizers.sh [asan|tsan|all] [JOBS]
set -euo pipefail
cd "$(dirname "$0")/../.."
which=${1:-all}
jobs=${2:-2}
timed() {  # timed LABEL COMMAND...: runs it and prints the label with its wall time
  local label=$1 start rc=0
  shift
  start=$(date +%s)
  "$@" || rc=$?
  echo "== $label: $(( $(date +%s) - start )) s (exit $rc)"
  return $rc
}
status=0
if [ "$which" = asan ] || [ "$which" = all ]; then
  timed "asan configure" cmake --preset asan > /dev/null
  timed "asan build" cmake --build build-asan -j"$jobs" | tail -n 1
  timed "asan ctest (all tests)" ctest --preset asan -j"$jobs" || status=1
fi
if [ "$which" = tsan ] || [ "$which" = all ]; then
  timed "tsan configure" cmake --preset tsan > /dev/null
  # Only what the threaded tests run (the tsan test preset's filter): the rest adds build time, not coverage.
  timed "tsan build" cmake --build build-tsan -j"$jobs" --target nn_tests render_test c_trainer_test denoise_cli | tail -n 1
  timed "tsan ctest (threaded tests)" ctest --preset tsan -j"$jobs" || status=1
fi
exit $status
