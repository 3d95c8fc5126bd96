#!/usr/bin/env bash
# Set everything up (first run only) and run the whole test suite on two workers.
# Extra arguments go to pytest, e.g. ./test.sh -m "not slow" for the quick subset.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$root/scripts/bootstrap.sh"
cd "$root"
exec "$root/.venv/bin/python" -m pytest -n 2 "$@"
