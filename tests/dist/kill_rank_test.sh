#!/bin/sh
# `mpirun -np 2 denoise train` as a user runs it: SIGUSR1 to mpirun stops both ranks at an episode boundary
# with a checkpoint (exit 0); the same command resumes; a rank that dies (SIGKILL) then ends the whole job
# with an error within a bounded time, the last checkpoint stays loadable (an evaluation reads it), and
# another process count is refused.
#   kill_rank_test.sh DENOISE MPIEXEC WORKDIR
set -eu
denoise=$1
mpiexec=$2
run=$3/kill_rank_run
rm -rf "$run" "$run.log" "$run.err"
mkdir -p "$(dirname "$run")"
train="$denoise train --preset debug --set train.batch_size=4 --steps 10000000 --threads 1 --out $run"
# A clean stop: mpirun forwards SIGUSR1 to the ranks, which agree to stop at the next episode boundary.
"$mpiexec" --oversubscribe -np 2 $train > "$run.stop.log" 2>&1 &
job=$!
i=0
while [ ! -f "$run/ckpt/latest" ] && [ $i -lt 1200 ]; do sleep 0.1; i=$((i + 1)); done
kill -USR1 $job
set +e
wait $job
rc=$?
set -e
[ $rc -eq 0 ] || { echo "FAILED: a stopped 2-process run exited $rc"; cat "$run.stop.log"; exit 1; }
grep -q "stopped at .* env steps with a checkpoint" "$run.stop.log" || { echo "FAILED: no clean stop"; cat "$run.stop.log"; exit 1; }
stopped=$(cat "$run/ckpt/latest")
# The same command resumes; then rank 1 dies.
"$mpiexec" --oversubscribe -np 2 $train > "$run.log" 2>&1 &
job=$!
i=0
while ! grep -q "resuming" "$run.log" 2> /dev/null && [ $i -lt 1200 ]; do sleep 0.1; i=$((i + 1)); done
grep -q "resuming .* at $stopped env steps" "$run.log" || { echo "FAILED: the run did not resume at $stopped"; cat "$run.log"; kill -9 $job; exit 1; }
i=0
while [ "$(cat "$run/ckpt/latest")" = "$stopped" ] && [ $i -lt 1200 ]; do sleep 0.1; i=$((i + 1)); done
[ "$(cat "$run/ckpt/latest")" != "$stopped" ] || { echo "FAILED: no new checkpoint after 120 s"; cat "$run.log"; kill -9 $job; exit 1; }
sleep 1  # well into the next training round
pid=""
for p in $(pgrep -f "$denoise train"); do
  if tr '\0' '\n' < "/proc/$p/environ" 2> /dev/null | grep -qx OMPI_COMM_WORLD_RANK=1; then pid=$p; fi
done
[ -n "$pid" ] || { echo "FAILED: no process of rank 1"; kill -9 $job; exit 1; }
start=$(date +%s)
kill -9 "$pid"
i=0
while kill -0 $job 2> /dev/null && [ $i -lt 600 ]; do sleep 0.1; i=$((i + 1)); done
if kill -0 $job 2> /dev/null; then
  echo "FAILED: the job still runs 60 s after rank 1 died"
  pkill -9 -f "$denoise train" || true
  exit 1
fi
set +e
wait $job
rc=$?
set -e
elapsed=$(($(date +%s) - start))
[ $rc -ne 0 ] || { echo "FAILED: mpiexec exited 0 after a rank died"; exit 1; }
echo "rank 1 killed at checkpoint $(cat "$run/ckpt/latest"): the job ended (exit $rc) ${elapsed} s later"
# The last checkpoint loads and plays.
"$denoise" eval --run "$run" --episodes 1 --threads 1
# One process on the 2-process run: refused, with the count to use.
if $train --distributed none 2> "$run.err"; then echo "FAILED: one process resumed a 2-process run"; exit 1; fi
grep -q "made by 2 processes" "$run.err" && grep -q "mpirun -np 2" "$run.err" || { echo "FAILED: unclear refusal:"; cat "$run.err"; exit 1; }
echo "kill_rank_test: ok"
