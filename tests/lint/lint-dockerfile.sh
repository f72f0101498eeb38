#!/usr/bin/env bash
# Lints a Dockerfile with dockerfile-utils (npm). Any diagnostic fails, warnings included: the
# linter's own exit code counts errors only.
#
#   lint-dockerfile.sh LINTER DOCKERFILE                   pass iff the file has no diagnostics
#   lint-dockerfile.sh LINTER DOCKERFILE --expect TEXT...  pass iff every TEXT is among the
#                                                          linter's messages (checks the checker)
set -euo pipefail

linter=${1:?usage: lint-dockerfile.sh LINTER DOCKERFILE [--expect TEXT...]}
file=${2:?usage: lint-dockerfile.sh LINTER DOCKERFILE [--expect TEXT...]}
shift 2

if [[ ! -x "$linter" ]]; then
  echo "dockerfile-utils not found ('$linter'): run scripts/install-deps.sh test, then re-run cmake" >&2
  exit 1
fi
[[ -f "$file" ]] || { echo "no such Dockerfile: $file" >&2; exit 1; }

# --json prints one JSON array; it is exactly "[]" when there is nothing to report.
set +e
json=$("$linter" lint --json "$file")
rc=$?
set -e
if [[ $rc -gt 1 || "$json" != \[* ]]; then
  echo "dockerfile-utils failed (exit $rc): $json" >&2
  exit 1
fi

if [[ $# -eq 0 ]]; then
  if [[ "$json" == "[]" ]]; then
    echo "$file: no lint diagnostics"
    exit 0
  fi
  echo "$file: lint diagnostics (warnings count as failures):" >&2
  "$linter" lint "$file" >&2 || true
  exit 1
fi

[[ "$1" == --expect ]] || { echo "unknown argument: $1" >&2; exit 2; }
shift
[[ $# -gt 0 ]] || { echo "--expect needs at least one message" >&2; exit 2; }
missing=0
for text in "$@"; do
  if [[ "$json" != *"\"message\":\"$text\""* ]]; then
    echo "expected the linter to report \"$text\" for $file; it reported: $json" >&2
    missing=1
  fi
done
[[ $missing -eq 0 ]] && echo "$file: linter reported all $# expected diagnostics"
exit $missing
