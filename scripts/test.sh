#!/usr/bin/env bash
# README command 2: set up (idempotent), then run every test of the repository.
# The test directories (src/caster_sim/test, src/caster_bench/test, tests/) come from
# `testpaths` in pytest.ini, so extra arguments go straight to pytest:
#   ./scripts/test.sh                      everything
#   ./scripts/test.sh -k workspace -x      a subset
#   ./scripts/test.sh tests/test_workspace.py
# Exits non-zero when a test fails and also when pytest collected no test (its exit code 5).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" --with-workspace
cd "$ROOT"   # pytest.ini's testpaths only apply when pytest starts in the rootdir

rc=0
python -m pytest "$@" || rc=$?
if [[ $rc -eq 5 ]]; then
    echo "scripts/test.sh: FAILED: pytest collected no tests (exit code 5)" >&2
fi
exit "$rc"
