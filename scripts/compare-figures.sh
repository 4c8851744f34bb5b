#!/usr/bin/env bash
# Two folders of scripts/deterministic-figures.sh compared: each output and each learned table or
# episode log the same, or where it differs. Exit 1 when anything differs.
# Usage: bash scripts/compare-figures.sh A B
set -uo pipefail
a=${1:?usage: compare-figures.sh A B}
b=${2:?usage: compare-figures.sh A B}
rc=0
for f in qseeds calibrate compare limit circle qspeed dqn; do
  if cmp -s "$a/$f.txt" "$b/$f.txt"; then echo "$f: the same"; else
    echo "$f: DIFFERS"; diff "$a/$f.txt" "$b/$f.txt" | head -n 6; rc=1; fi
done
for f in q1/q_table.npy q2/q_table.npy q3/q_table.npy q4/q_table.npy qs0/q_table.npy \
         dqn1/episodes.csv; do
  if cmp -s "$a/$f" "$b/$f"; then echo "$f: the same bytes"; else echo "$f: DIFFERS"; rc=1; fi
done
exit $rc
