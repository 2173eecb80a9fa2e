#!/usr/bin/env bash
# Soak of the DDS tests: run the DDS part of the suite N times in a row, exactly as
# scripts/test.sh runs it, and print the tally: runs green and red, and how often each
# failing test failed. A flaky DDS test is a defect (most often in a node): this is how
# one is found, and how "no flake" is shown.
#   ./scripts/soak.sh                  5 runs of the DDS part
#   ./scripts/soak.sh 20               20 runs
#   ./scripts/soak.sh 10 tests/integration/test_faults.py -k restarted
#                                      10 runs of a subset (arguments after N go to pytest)
# Every run's output and junit file stay in the folder printed at the start. Exits 0 only
# when every run was green. No run is retried: a failure counts as it is.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
runs=5
if [[ $# -gt 0 && $1 =~ ^[0-9]+$ ]]; then
    runs=$1
    shift
fi
if [[ $runs -lt 1 ]]; then
    echo "scripts/soak.sh: runs=$runs must be at least 1" >&2
    exit 2
fi
"$ROOT/scripts/setup.sh"
logs="$(mktemp -d "${TMPDIR:-/tmp}/caster-soak.XXXXXX")"
echo "soak: $runs runs of the DDS part; output of each run in $logs"

green=0
declare -A failures=()
for ((i = 1; i <= runs; i++)); do
    start=$SECONDS
    rc=0
    "$ROOT/scripts/test.sh" --bench-part dds --junitxml="$logs/run_$i.xml" "$@" \
        > "$logs/run_$i.log" 2>&1 || rc=$?
    took=$((SECONDS - start))
    # pytest's closing line, e.g. "=== 2 failed, 257 passed in 301.2s ==="
    summary="$(grep -E '^=+ .*(passed|failed|error).* =+$' "$logs/run_$i.log" | tail -1 |
               sed -E 's/^=+ //; s/ =+$//')"
    if [[ $rc -eq 0 ]]; then
        green=$((green + 1))
        echo "run $i/$runs: green in ${took} s ($summary)"
    else
        echo "run $i/$runs: RED (exit $rc) in ${took} s ($summary)"
        while read -r test; do
            [[ -n $test ]] && failures[$test]=$((${failures[$test]:-0} + 1))
        done < <(grep -E '^(FAILED|ERROR) ' "$logs/run_$i.log" | awk '{print $2}')
    fi
done

echo "soak: $green of $runs runs green, $((runs - green)) red"
for test in "${!failures[@]}"; do
    echo "  failed ${failures[$test]} of $runs: $test"
done | sort
[[ $green -eq $runs ]]
