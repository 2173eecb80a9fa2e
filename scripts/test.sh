#!/usr/bin/env bash
# README command 2: set up (idempotent), then run every test of the repository.
# The test directories (src/caster_sim/test, src/caster_bench/test, tests/) come from
# `testpaths` in pytest.ini, so extra arguments go straight to pytest:
#   ./scripts/test.sh                      everything
#   ./scripts/test.sh -k workspace -x      a subset
#   ./scripts/test.sh tests/test_workspace.py
# Exits non-zero when a test fails and also when pytest collected no test (its exit code 5).
# Extra arguments go to both parts below.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" --with-workspace
cd "$ROOT"   # pytest.ini's testpaths only apply when pytest starts in the rootdir

# Two parts (conftest.py --bench-part): the tests that start no DDS participant spread over
# the cores (pytest-xdist, one worker per core, a module's tests on one worker); then those
# that do, one at a time (nodes under load lose discovery races and real-time pacing).
# Exit code 5 of a part means all its tests were deselected.
# The part's own options come last, so that they win over the caller's (-n, --bench-part).
rc_local=0
python -m pytest "$@" -n auto --dist loadscope --bench-part local || rc_local=$?
rc_dds=0
stop_first=false
for arg in "$@"; do
    [[ $arg == -x || $arg == --exitfirst || $arg == --maxfail* ]] && stop_first=true
done
if [[ $stop_first == true && $rc_local -ne 0 && $rc_local -ne 5 ]]; then
    echo "scripts/test.sh: a local test failed and the arguments stop at the first failure: the DDS tests were not run" >&2
    rc_dds=5
else
    python -m pytest "$@" -n 0 --bench-part dds || rc_dds=$?
fi
for rc in "$rc_local" "$rc_dds"; do
    if [[ $rc -ne 0 && $rc -ne 5 ]]; then
        echo "scripts/test.sh: FAILED (local tests: exit $rc_local, DDS tests: exit $rc_dds)" >&2
        exit "$rc"
    fi
done
if [[ $rc_local -eq 5 && $rc_dds -eq 5 ]]; then
    echo "scripts/test.sh: FAILED: pytest collected no tests (exit code 5)" >&2
    exit 5
fi
exit 0
