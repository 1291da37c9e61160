#!/bin/sh
# Interleaved A/B of one `denoise bench train` row between two builds: round by round, the old binary then
# the new one, so machine load hits both alike; prints each round and the median of the per-round ratios.
#
#   bench/train/ab_update.sh OLD_DENOISE NEW_DENOISE ROUNDS [bench train options, e.g. --rows model_update]
#   env: NEW_OPTIONS: more options for the new side only, e.g. NEW_OPTIONS="--set model.cnn_norm=channel" with the
#        same binary twice compares two settings of one build.
set -eu
[ $# -ge 3 ] || { echo "usage: $0 OLD_DENOISE NEW_DENOISE ROUNDS [bench train options]" >&2; exit 2; }
old=$1 new=$2 rounds=$3
shift 3
ms() { bin=$1; shift; "$bin" bench train "$@" --json | tail -1 | sed -n 's/.*"ms": \([0-9.]*\).*/\1/p'; }
ratios=""
i=1
while [ "$i" -le "$rounds" ]; do
  a=$(ms "$old" "$@")
  # shellcheck disable=SC2086 # NEW_OPTIONS is split into words on purpose
  b=$(ms "$new" "$@" ${NEW_OPTIONS:-})
  r=$(awk -v a="$a" -v b="$b" 'BEGIN { printf "%.4f", b / a }')
  echo "round $i: old $a ms, new $b ms, new/old $r"
  ratios="$ratios $r"
  i=$((i + 1))
done
echo "$ratios" | tr ' ' '\n' | sed '/^$/d' | sort -g |
  awk '{ v[NR] = $1 } END { m = NR % 2 ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2; printf "median new/old %.4f over %d rounds\n", m, NR }'
