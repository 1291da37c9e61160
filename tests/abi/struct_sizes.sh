#!/usr/bin/env bash
# The size of every public struct at each commit that changed include/denoise (x86-64, this compiler): the
# release history that bindings_c/struct_abi.h records. Run from the repository: tests/abi/struct_sizes.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
structs=$(grep -h "^typedef struct dn_[a-z_]* {" include/denoise/*.h | sed 's/typedef struct \(dn_[a-z_]*\) {/\1/')
for c in $(git log --reverse --format=%h -- include/denoise CMakeLists.txt); do
  d=$tmp/$c
  mkdir -p "$d"
  git archive "$c" include/denoise CMakeLists.txt | tar -x -C "$d"
  v=$(sed -n 's/^project(denoise VERSION \([0-9.]*\).*/\1/p' "$d/CMakeLists.txt")
  [ -f "$d/include/denoise/version.h.in" ] && sed 's/@PROJECT_VERSION_[A-Z]*@/0/; s/@PROJECT_VERSION@/x/' \
    "$d/include/denoise/version.h.in" > "$d/include/denoise/version.h"
  {
    echo '#include <stdio.h>'
    for h in "$d"/include/denoise/*.h; do echo "#include <denoise/$(basename "$h")>"; done
    echo 'int main(void) {'
    for s in $structs; do
      grep -q "typedef struct $s {" "$d"/include/denoise/*.h && echo "printf(\"$s=%zu \", sizeof($s));"
    done
    echo 'printf("\n"); return 0; }'
  } > "$d/p.c"
  if cc -std=c99 -I"$d/include" "$d/p.c" -o "$d/p" 2> /dev/null; then echo "$c $v $("$d/p")"; else echo "$c $v (does not compile)"; fi
done
