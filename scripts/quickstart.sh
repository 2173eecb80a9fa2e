#!/usr/bin/env bash
# README command 1: set up (idempotent), then run the main job: simulate case 1, plot it,
# and print the stability summary as JSON.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" --with-workspace
cd "$ROOT"   # relative output paths (out/...) land in the checkout

# ---- the main job: the one place to change what the quick start runs --------------------
main_job() {
    caster-bench simulate --case 1 --speed 2.0 --plot out/quickstart_case1.png
    caster-bench stability --json
}
# ------------------------------------------------------------------------------------------

mkdir -p out
main_job
