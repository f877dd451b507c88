#!/usr/bin/env bash
# Fails if a C++ source of the tree differs from what clang-format-14 makes of it with the
# tree's .clang-format. Lists the files; `clang-format-14 -i FILE` fixes one.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format-14 >/dev/null || { echo "check-format: clang-format-14 not found (scripts/install-deps.sh installs it)" >&2; exit 1; }
mapfile -t files < <(git ls-files -- include src tests examples benchmarks fuzz python 2>/dev/null | grep -E '\.(hpp|cpp|h)$' ||
                     find include src tests examples benchmarks fuzz python -name '*.[ch]pp' -o -name '*.h')
bad=()
for f in "${files[@]}"; do
  clang-format-14 --dry-run --Werror "$f" >/dev/null 2>&1 || bad+=("$f")
done
if [ ${#bad[@]} -gt 0 ]; then
  echo "check-format: ${#bad[@]} file(s) not formatted with clang-format-14:" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "check-format: ${#files[@]} files formatted"
