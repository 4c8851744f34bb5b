#!/usr/bin/env bash
# README's deterministic figures with libm's sines and with the default (portable) ones, their
# outputs compared (timings and the printed command left out): Q-learning seeds 1-4 and their
# drives, calibrate, compare (race_city and a 20-track suite), limit, the hand controller with
# the friction circle, q-speed seed 0, Double DQN seed 1. About 15 minutes on 2 cores.
# Usage: bash scripts/trig-figures.sh [DIR] (default runs/trig-figures).
set -uo pipefail
cd "$(dirname "$0")/.."
LF=$PWD/.venv/bin/linefollow
DIR=${1:-runs/trig-figures}
mkdir -p "$DIR" && cd "$DIR"
for t in libm portable; do
  o=out_$t; mkdir -p $o
  for s in 1 2 3 4; do
    $LF train --episodes 2000 --seed $s --out $o/q$s --quiet --trig $t | head -n 1 | sed 's/ in [0-9.]* s$//'
  done > $o/qseeds.txt
  for s in 1 2 3 4; do
    $LF drive --q-table $o/q$s/q_table.npy --laps 3 --trig $t
    $LF drive --q-table $o/q$s/q_table.npy --laps 3 --track race_city_inner --trig $t
  done >> $o/qseeds.txt
  $LF calibrate --trig $t | grep -v "^reproduce:" | sed 's/, [0-9.]* s)$/)/' > $o/calibrate.txt
  { $LF compare --trig $t; $LF compare --suite 20 --trig $t; } | grep -v "^command:" > $o/compare.txt
  { for c in 33.5 40 50 60; do $LF limit --max-wheel-speed $c --trig $t; done
    $LF limit --friction-circle --trig $t; $LF limit --track race_city_inner --trig $t; } > $o/limit.txt
  for set in 25,22.6,21.6,20.6,20 30,27.1,25.9,24.7,24 33,29.6,28.2,26.8,26 \
             33.5,30.1,28.7,27.3,26.5 34,30.6,29.2,27.8,27; do
    $LF drive --policy hand --hand-speeds $set --laps 1 --max-time 120 --friction-circle --trig $t
  done > $o/circle.txt
  $LF train --algo q-speed --episodes 2000 --seed 0 --out $o/qs0 --quiet --trig $t > /dev/null
  $LF drive --q-table $o/qs0/q_table.npy --laps 3 --trig $t > $o/qspeed.txt
  $LF train --algo double-dqn --obs rows --seed 1 --out $o/dqn1 --quiet --trig $t > /dev/null
  $LF drive --model $o/dqn1/model.pt --laps 3 --trig $t > $o/dqn.txt
done
for f in qseeds calibrate compare limit circle qspeed dqn; do
  if cmp -s out_libm/$f.txt out_portable/$f.txt; then echo "$f: the same"; else
    echo "$f: DIFFERS"; diff out_libm/$f.txt out_portable/$f.txt | head -n 6; fi
done
for f in q1/q_table.npy q2/q_table.npy q3/q_table.npy q4/q_table.npy qs0/q_table.npy \
         dqn1/episodes.csv; do
  cmp -s out_libm/$f out_portable/$f && echo "$f: the same bytes" || echo "$f: DIFFERS"
done
