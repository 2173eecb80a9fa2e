#!/usr/bin/env bash
# README command 2: set up (idempotent), then run every test of the repository.
# The test directories (src/caster_sim/test, src/caster_bench/test, tests/) come from
# `testpaths` in pytest.ini, so extra arguments go straight to pytest:
#   ./scripts/test.sh                          everything
#   ./scripts/test.sh --bench-part dds         one part only (local or dds), run as below
#   ./scripts/test.sh tests/test_workspace.py  one file (its tests in their part)
#   ./scripts/test.sh -k workspace -x          a subset
# Exits non-zero when a test fails and also when pytest collected no test (its exit code 5).
# Extra arguments go to both parts below.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" --with-workspace
cd "$ROOT"   # pytest.ini's testpaths only apply when pytest starts in the rootdir

# Two parts (conftest.py --bench-part), one after the other, each spread over the cores
# with pytest-xdist: the tests that start no DDS participant, then those that do, every
# worker on a ROS_DOMAIN_ID of its own (conftest.py), so the benches of two workers never
# meet. A worker runs a group of tests at a time (a module, unless its tests name finer
# groups: their fixtures and caches stay in one process), the heavy groups first
# (conftest.py), so that no long group is left for the end.
# docs/install.md says which part a new test belongs to and what it may cost.
# The part's own options come last, so that they win over the caller's (-n, --dist).
SCHEDULE=(-n auto --dist loadgroup --no-loadscope-reorder --durations=15)
LOCAL=("${SCHEDULE[@]}" --bench-part local)
DDS=("${SCHEDULE[@]}" --bench-part dds)

# --bench-part local|dds (or =local, =dds) runs that part alone.
parts=(local dds)
args=()
while [[ $# -gt 0 ]]; do
    case $1 in
        --bench-part) parts=("${2:?--bench-part needs local, dds or all}"); shift 2 ;;
        --bench-part=*) parts=("${1#*=}"); shift ;;
        *) args+=("$1"); shift ;;
    esac
done
case ${parts[*]} in
    local | dds | 'local dds') ;;
    all) parts=(local dds) ;;
    *) echo "scripts/test.sh: --bench-part=${parts[*]} is not one of local, dds, all" >&2; exit 2 ;;
esac
stop_first=false
for arg in "${args[@]+"${args[@]}"}"; do
    [[ $arg == -x || $arg == --exitfirst || $arg == --maxfail* ]] && stop_first=true
done

rc_local=5
rc_dds=5
for part in "${parts[@]}"; do
    if [[ $part == local ]]; then
        rc_local=0
        python -m pytest "${args[@]+"${args[@]}"}" "${LOCAL[@]}" || rc_local=$?
    elif [[ $stop_first == true && $rc_local -ne 0 && $rc_local -ne 5 ]]; then
        echo "scripts/test.sh: a local test failed and the arguments stop at the first failure: the DDS tests were not run" >&2
    else
        rc_dds=0
        python -m pytest "${args[@]+"${args[@]}"}" "${DDS[@]}" || rc_dds=$?
    fi
done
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
