#!/usr/bin/env bash
# README command 1: set up (idempotent), then run the main job: the paper's occurrence-speed
# experiment for case 1 on the ROS bench, with its verdicts, bag and plots.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" --with-workspace
cd "$ROOT"   # relative output paths (out/...) land in the checkout
# The bench's nodes find each other on this machine only, unless the caller says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

# ---- the main job: the one place to change what the quick start runs --------------------
main_job() {
    # The paper's occurrence-speed experiment for case 1 on the ROS bench (nodes on DDS):
    # prints the verdict of every hit and the occurrence speed; writes the bag, Fig. 13's
    # data and plot, and the lateral acceleration of the first shimmy read from the bag.
    # Extra arguments of quickstart.sh go to it; a --case or --out among them replaces the
    # default here (occurrence refuses an option given twice).
    local case_opt=(--case 1) out_opt=(--out out/occurrence) arg
    for arg in "$@"; do
        case $arg in
            --case | --case=*) case_opt=() ;;
            --out | --out=*) out_opt=() ;;
        esac
    done
    caster-bench occurrence "${case_opt[@]}" "${out_opt[@]}" "$@"
}
# ------------------------------------------------------------------------------------------

mkdir -p out
main_job "$@"
