#!/usr/bin/env bash
# Checks that every C and C++ file of the repository is formatted as .clang-format says
# (clang-format 14, Debian's `clang-format`); prints the files that are not and fails.
# To format them: clang-format -i --style=file FILE...
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh clang-format
mapfile -t files < <(git ls-files '*.cpp' '*.hpp' '*.h' '*.c' ':!:tests/data/*')
bad=()
for f in "${files[@]}"; do
  clang-format --dry-run --Werror --style=file "$f" >/dev/null 2>&1 || bad+=("$f")
done
if [ ${#bad[@]} -gt 0 ]; then
  echo "check_format: ${#bad[@]} file(s) not formatted as .clang-format says:" >&2
  printf '  %s\n' "${bad[@]}" >&2
  echo "format them with: clang-format -i --style=file FILE..." >&2
  exit 1
fi
echo "check_format: ${#files[@]} files formatted"
