#!/bin/sh
# The ABI of libdenoise.so against the committed baseline (tests/abi/libdenoise.abi, abidw's dump): a
# change that breaks older callers fails, unless the SONAME (the project's major version) and the
# baseline are updated together. Appending struct fields is allowed (tests/abi/allowed.supp).
#   tests/abi/abi_check.sh LIBDENOISE_SO            check (exit 77 when abigail-tools are absent)
#   tests/abi/abi_check.sh LIBDENOISE_SO --update   write the baseline from this build
set -eu
lib=$1
here=$(cd "$(dirname "$0")" && pwd)
src=$(dirname "$(dirname "$here")")
baseline=$here/libdenoise.abi
command -v abidw > /dev/null && command -v abidiff > /dev/null ||
  { echo "abidw/abidiff absent (Debian package abigail-tools): skipped"; exit 77; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
abidw --headers-dir "$src/include/denoise" --drop-private-types --no-show-locs --no-corpus-path \
  --suppressions "$here/dump.supp" --out-file "$tmp/current.abi" "$lib"
if [ "${2:-}" = "--update" ]; then
  cp "$tmp/current.abi" "$baseline"
  echo "wrote $baseline ($(grep -c '<function-decl' "$baseline") functions)"
  exit 0
fi
soname() { sed -n "s/.*soname='\([^']*\)'.*/\1/p" "$1" | head -n 1; }
if [ "$(soname "$baseline")" != "$(soname "$tmp/current.abi")" ]; then
  echo "abi_check: the SONAME changed ($(soname "$baseline") -> $(soname "$tmp/current.abi")): write the new" \
       "baseline with '$0 $lib --update' in the same commit"
  exit 1
fi
set +e
abidiff --suppressions "$here/allowed.supp" "$baseline" "$tmp/current.abi" > "$tmp/report"
rc=$?
set -e
cat "$tmp/report"
# abidiff's exit bits: 1 error, 2 usage, 4 an ABI change, 8 an incompatible one.
if [ $((rc & 3)) -ne 0 ]; then echo "abi_check: abidiff failed ($rc)"; exit 1; fi
# Symbols only added (nothing removed or changed) are compatible: abidiff flags them as a change (bit 4) all the same.
only_added=no
if [ $((rc & 8)) -eq 0 ] && grep -q "^Functions changes summary: 0 Removed, 0 Changed" "$tmp/report" &&
   grep -q "^Variables changes summary: 0 Removed, 0 Changed" "$tmp/report"; then only_added=yes; fi
if [ $((rc & 12)) -ne 0 ] && [ $only_added = no ]; then
  echo "abi_check: the ABI changed in a way older callers cannot follow (above). Undo it, or bump the" \
       "major version (the SONAME) and write the baseline with '$0 $lib --update' together."
  exit 1
fi
added=$(sed -n 's/.*Removed, [0-9]* Changed.*, \([0-9]*\) Added functions.*/\1/p' "$tmp/report")
[ "${added:-0}" = 0 ] || echo "abi_check: $added function(s) added (compatible); refresh the baseline with --update"
echo "abi_check: ok ($(grep -c '<function-decl' "$baseline") functions in the baseline)"
