#!/usr/bin/env bash
# Every symbol that libdenoise.so exports must carry the dn_ prefix. Usage: exported_symbols_test.sh LIB
set -euo pipefail
symbols=$(nm -D --defined-only "$1" | awk '{print $3}')
count=$(echo "$symbols" | grep -c '^dn_' || true)
foreign=$(echo "$symbols" | grep -v '^dn_' || true)
if [ -n "$foreign" ]; then
  echo "symbols outside the dn_ prefix:"
  echo "$foreign"
  exit 1
fi
[ "$count" -gt 10 ] || { echo "only $count dn_ symbols exported"; exit 1; }
echo "exported_symbols_test: $count dn_ symbols, 0 foreign"
