#!/usr/bin/env bash
# The bench fuzzer (tests/integration/test_bench_fuzz.py) for longer than the suite's 90 s:
# random scenarios on the real bench (fires, restarts of the simulator and the detector, a
# second simulator, imu_rate_hz changes, a recorder killed and recovered), each checked
# for one verdict per applied hit, analyze agreeing with every verdict and the loss
# figures equal to an independent count of the bag.
#   ./scripts/fuzz_bench.sh                 10 minutes, a seed from the clock
#   ./scripts/fuzz_bench.sh 3600 1234       an hour from seed 1234 (scenarios 1234, 1235, ...)
# Prints every scenario's figures and the totals; the summary lines (JSON) also go to
# fuzz_bench.jsonl in the current directory. A failing scenario prints its seed.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SECONDS_WANTED="${1:-600}"
[[ $SECONDS_WANTED =~ ^[0-9]+$ && $SECONDS_WANTED -ge 60 ]] || {
    echo "scripts/fuzz_bench.sh: SECONDS=$SECONDS_WANTED must be a whole number >= 60" >&2
    exit 2
}
if [[ $# -ge 2 ]]; then
    [[ $2 =~ ^[0-9]+$ ]] || { echo "scripts/fuzz_bench.sh: SEED=$2 must be a whole number >= 0" >&2; exit 2; }
    export CASTER_BENCH_FUZZ_SEED="$2"
fi
"$ROOT/scripts/setup.sh"
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" --with-workspace
export CASTER_BENCH_FUZZ_S="$SECONDS_WANTED"
export CASTER_BENCH_FUZZ_SUMMARY="$PWD/fuzz_bench.jsonl"
cd "$ROOT"
exec python -m pytest tests/integration/test_bench_fuzz.py -n 0 -q -s -p no:cacheprovider
