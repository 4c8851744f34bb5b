#!/usr/bin/env bash
# Issue 14's pixel learner: `train --algo double-dqn --obs rows` with its defaults for seeds 0-2,
# one after another: the load before each run, the whole command's wall and CPU time, the
# learning wall time (records.json), 3 laps of race_city and of race_city_inner; then seed 0's
# plots (`linefollow plot`). The learning curve of the README: scripts/dqn_wall_curve.py.
# Usage: bash scripts/dqn-figures.sh [DIR] (runs in DIR/dqn<S>, default runs/figures).
set -uo pipefail
cd "$(dirname "$0")/.."
LF=.venv/bin/linefollow
DIR=${1:-runs/figures}
mkdir -p "$DIR"
for s in 0 1 2; do
  echo "seed $s: load before: $(uptime | sed 's/.*load average/load average/')"
  TIMEFORMAT="seed $s: train command %R s wall, %U s user CPU"
  { time $LF train --algo double-dqn --obs rows --seed "$s" --out "$DIR/dqn$s" --quiet > /dev/null; } 2>&1
  .venv/bin/python -c "import json, sys; r = json.load(open(sys.argv[1])); print(f'seed $s: \
learning {r[\"learning_time_s\"]} s wall, {r[\"steps\"]} steps, {r[\"gradient_steps\"]} gradient steps')" \
    "$DIR/dqn$s/records.json"
  $LF drive --model "$DIR/dqn$s/model.pt" --laps 3
  $LF drive --model "$DIR/dqn$s/model.pt" --laps 3 --track race_city_inner
done
$LF plot "$DIR/dqn0"      # its training episodes, with a learning wall-time axis
