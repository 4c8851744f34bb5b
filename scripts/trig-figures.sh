#!/usr/bin/env bash
# README's deterministic figures (scripts/deterministic-figures.sh) with libm's sines and with the
# default (portable) ones, compared (scripts/compare-figures.sh). About 15 minutes on 2 cores.
# Usage: bash scripts/trig-figures.sh [DIR] (default runs/trig-figures).
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
DIR=${1:-runs/trig-figures}
bash "$here/deterministic-figures.sh" "$DIR/out_libm" --trig libm
bash "$here/deterministic-figures.sh" "$DIR/out_portable"
bash "$here/compare-figures.sh" "$DIR/out_libm" "$DIR/out_portable"
