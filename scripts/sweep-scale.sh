#!/usr/bin/env bash
# Ray sweep scaling, as README "Sweeps on Ray" and docs/sweeps.md report it: 100 Q-learning
# trials on one local Ray node of 1 CPU, then on two, then the 400-trial sweep on the embedded
# cluster; prints one line per run (wall time of Tune, trials/min, Ray overhead per trial) and
# the two-node / one-node ratio. Local nodes run on free ports with their own temp folders and
# are stopped by process id (linefollow.sweeps.localray), never by `ray stop`.
#
#   bash scripts/sweep-scale.sh [OUT]          # default OUT: a new temp folder, removed after
#   SKIP_400=1 bash scripts/sweep-scale.sh     # only one node vs two
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-.venv/bin}
KEEP=${1:-}
OUT=${1:-$(mktemp -d /tmp/lfscale-XXXXXX)}
[ -n "$KEEP" ] || trap 'rm -rf "$OUT"' EXIT
TRACKS100=race_city,race_city_inner,random:1..3
TRACKS400=race_city,race_city_inner,random:1..18

run() {   # NAME: then the command; the load before and after goes beside its figures
    local name=$1; shift
    echo "load before $name: $(uptime | sed 's/.*load average: //')" >"$OUT/$name.load"
    local t0; t0=$(date +%s.%N)
    nice -n 10 "$@" >"$OUT/$name.log" 2>&1 || { tail -5 "$OUT/$name.log"; exit 1; }
    echo "load after $name: $(uptime | sed 's/.*load average: //')" >>"$OUT/$name.load"
    echo "$t0 $(date +%s.%N)" >"$OUT/$name.wall"
}

mkdir -p "$OUT"
for n in 1 2; do
    run "n$n" "$BIN/python" -m linefollow.sweeps.localray --nodes "$n" -- "$BIN/linefollow" sweep \
        --seeds 0..19 --tracks "$TRACKS100" --address '{address}' --out "$OUT/n$n/sweep"
done
if [ -z "${SKIP_400:-}" ]; then
    run s400 "$BIN/linefollow" sweep --seeds 0..19 --tracks "$TRACKS400" --out "$OUT/s400/sweep"
fi
"$BIN/python" - "$OUT" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
rate = {}
for name in ("n1", "n2", "s400"):
    f = out / name / "sweep" / "summary.json"
    if not f.exists():
        continue
    s = json.loads(f.read_text())
    r = s["ray"]
    rate[name] = r["trials_per_minute"]
    load = " | ".join((out / f"{name}.load").read_text().split("\n")[:2])
    t0, t1 = map(float, (out / f"{name}.wall").read_text().split())
    print(f"{name}: {r['trials_run']} trials ({s['finished']} finished) on {r['nodes']} node(s), "
          f"{r['slots']} slots, {r['tune_trials']} Tune trials: command {t1 - t0:.1f} s (Ray start and "
          f"stop included), Tune wall {r['wall_time_s']:.1f} s, "
          f"{r['trials_per_minute']} trials/min, trial time {r['trial_time_sum_s']:.1f} s, Ray overhead "
          f"{r['overhead_per_trial_s']:.3f} s per trial = {r['overhead_fraction']:.1%} ({load})")
if "n1" in rate and "n2" in rate:
    print(f"two nodes / one node: {rate['n2'] / rate['n1']:.2f} x the trials per minute")
PY
