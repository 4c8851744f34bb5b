#!/usr/bin/env bash
# README's deterministic figures, written to OUT so that two codes or two settings can be
# compared (scripts/compare-figures.sh A B): Q-learning seeds 1-4 and their drives, calibrate,
# compare (race_city and a 20-track suite), limit, the hand controller with the friction
# circle, q-speed seed 0, Double DQN seed 1; timings and the printed command left out. OPTIONS
# go to every command (e.g. --trig libm). The code is whatever `linefollow` imports: another
# checkout's with PYTHONPATH=THAT/src. About 8 minutes on one core.
# Usage: bash scripts/deterministic-figures.sh OUT [OPTIONS...]
set -uo pipefail
LF=$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/linefollow
o=${1:?usage: deterministic-figures.sh OUT [OPTIONS...]}
shift
mkdir -p "$o"
for s in 1 2 3 4; do
  $LF train --episodes 2000 --seed $s --out $o/q$s --quiet "$@" | head -n 1 | sed 's/ in [0-9.]* s$//'
done > $o/qseeds.txt
for s in 1 2 3 4; do
  $LF drive --q-table $o/q$s/q_table.npy --laps 3 "$@"
  $LF drive --q-table $o/q$s/q_table.npy --laps 3 --track race_city_inner "$@"
done >> $o/qseeds.txt
$LF calibrate "$@" | grep -v "^reproduce:" | sed 's/, [0-9.]* s)$/)/' > $o/calibrate.txt
{ $LF compare "$@"; $LF compare --suite 20 "$@"; } | grep -v "^command:" > $o/compare.txt
{ for c in 33.5 40 50 60; do $LF limit --max-wheel-speed $c "$@"; done
  $LF limit --friction-circle "$@"; $LF limit --track race_city_inner "$@"; } > $o/limit.txt
for set in 25,22.6,21.6,20.6,20 30,27.1,25.9,24.7,24 33,29.6,28.2,26.8,26 \
           33.5,30.1,28.7,27.3,26.5 34,30.6,29.2,27.8,27; do
  $LF drive --policy hand --hand-speeds $set --laps 1 --max-time 120 --friction-circle "$@"
done > $o/circle.txt
$LF train --algo q-speed --episodes 2000 --seed 0 --out $o/qs0 --quiet "$@" > /dev/null
$LF drive --q-table $o/qs0/q_table.npy --laps 3 "$@" > $o/qspeed.txt
$LF train --algo double-dqn --obs rows --seed 1 --out $o/dqn1 --quiet "$@" > /dev/null
$LF drive --model $o/dqn1/model.pt --laps 3 "$@" > $o/dqn.txt
