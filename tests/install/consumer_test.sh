#!/usr/bin/env bash
# Install the build tree into a temporary prefix, then build a consumer against it twice: with CMake's
# find_package(denoise) and with pkg-config. Usage: consumer_test.sh BUILD_DIR SOURCE_DIR
# CFLAGS and LDFLAGS reach both consumers (a sanitizer build's consumers link the sanitizer's runtime).
set -euo pipefail
build=$1
src=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build" --prefix "$work/prefix" > "$work/install.log"
test -x "$work/prefix/bin/denoise"
"$work/prefix/bin/denoise" --version
libdir=$(ls -d "$work"/prefix/lib*/ | head -1)
test -e "$libdir/libdenoise.so.0"
cmake -S "$src/tests/install/consumer" -B "$work/build" -DCMAKE_PREFIX_PATH="$work/prefix" > "$work/configure.log"
cmake --build "$work/build" > "$work/build.log"
"$work/build/consumer"
export PKG_CONFIG_PATH="$libdir/pkgconfig"
# shellcheck disable=SC2086  # the flags are words
cc -std=c99 -Wall -Wextra -pedantic -Werror ${CFLAGS:-} "$src/tests/install/consumer/main.c" ${LDFLAGS:-} -o "$work/consumer_pc" \
  $(pkg-config --define-variable=prefix="$work/prefix" --cflags --libs denoise) -Wl,-rpath,"$libdir"
"$work/consumer_pc"
echo "consumer_test: 3 passed, 0 failed"
