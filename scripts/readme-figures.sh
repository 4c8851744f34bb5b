#!/usr/bin/env bash
# Re-measures the figures quoted in README.md, each with the command that produces it.
# Writes runs/figures/<name>.txt. About 25 minutes on 2 cores (the DQN and q-speed runs are most of it).
# Needs `make test`'s venv (torch for DQN) and, for the ROS figures, `make ros-deps`.
set -uo pipefail
cd "$(dirname "$0")/.."
LF=.venv/bin/linefollow
OUT=runs/figures
mkdir -p "$OUT"
say() { printf '\n== %s\n' "$*"; }

say "make run"
TIMEFORMAT="make run: %R s wall"
{ time make run RUN=runs/figures/demo; } > "$OUT/make-run.txt" 2>&1
tail -n 6 "$OUT/make-run.txt"

say "Q-learning, 2000 episodes on race_city, then 3 laps: seeds 0-4"
: > "$OUT/qlearning-seeds.txt"
for s in 0 1 2 3 4; do
  $LF train --episodes 2000 --seed "$s" --out "runs/figures/q$s" --quiet | head -n 1 >> "$OUT/qlearning-seeds.txt"
  $LF drive --q-table "runs/figures/q$s/q_table.npy" --laps 3 >> "$OUT/qlearning-seeds.txt"
  $LF drive --q-table "runs/figures/q$s/q_table.npy" --laps 3 --track race_city_inner >> "$OUT/qlearning-seeds.txt"
done
cat "$OUT/qlearning-seeds.txt"

say "same seed, same bytes"
$LF train --seed 0 --out runs/figures/q0-again --quiet > /dev/null
cmp runs/figures/q0/q_table.npy runs/figures/q0-again/q_table.npy && echo "q_table.npy identical" | tee "$OUT/determinism.txt"

say "hand controller at the fastest recorded set (Gazebo: 41.86 s)"
{ $LF drive --policy hand --laps 1; $LF drive --policy hand --laps 1 --ideal; } | tee "$OUT/hand.txt"

say "calibration against the recorded Gazebo lap times"
$LF calibrate | tee "$OUT/calibrate.txt" | tail -n 20

say "compare on race_city and on a 20-track suite"
{ $LF compare; $LF compare --suite 20; } | tee "$OUT/compare.txt"

say "the limit on race_city at several wheel caps, and with the friction circle"
{ for c in 33.5 40 50 60; do $LF limit --max-wheel-speed $c; done
  $LF limit --friction-circle; $LF limit --track race_city_inner
  $LF limit --track race_city_inner --friction-circle; } | tee "$OUT/limit.txt"

say "the friction circle: hand controller at every recorded set, the Q-table of seed 0"
: > "$OUT/friction-circle.txt"
for set in 25,22.6,21.6,20.6,20 30,27.1,25.9,24.7,24 33,29.6,28.2,26.8,26 33.5,30.1,28.7,27.3,26.5 34,30.6,29.2,27.8,27; do
  $LF drive --policy hand --hand-speeds $set --laps 1 --max-time 120 --friction-circle >> "$OUT/friction-circle.txt"
done
$LF drive --q-table runs/figures/q0/q_table.npy --laps 3 --friction-circle >> "$OUT/friction-circle.txt"
$LF train --seed 0 --friction-circle --out runs/figures/q0-circle --quiet | head -n 1 >> "$OUT/friction-circle.txt"
$LF drive --q-table runs/figures/q0-circle/q_table.npy --laps 3 --friction-circle >> "$OUT/friction-circle.txt"
cat "$OUT/friction-circle.txt"

say "the original's speed learner (q-speed): seeds 0-4, then with 6000 episodes"
for eps in 2000 6000; do
  $LF train --algo q-speed --episodes $eps --seeds 0..4 --jobs 2 --out "runs/figures/qs$eps" > "$OUT/q-speed-$eps.txt"
  for s in 0 1 2 3 4; do
    $LF drive --q-table "runs/figures/qs$eps/seed$s/q_table.npy" --laps 3 >> "$OUT/q-speed-$eps.txt"
  done
  cat "$OUT/q-speed-$eps.txt"
done

say "Double DQN from stacked camera rows, its defaults: seeds 0-2"
bash scripts/dqn-figures.sh runs/figures | tee "$OUT/dqn.txt"

say "benchmarks"
$LF bench | tee "$OUT/bench.txt"

say "SB3: the bench's PPO before and after (ratios), and that it learns (docs/toolchain.md)"
.venv/bin/python scripts/sb3-setups.py 1 2>/dev/null | tee "$OUT/sb3-setups.txt"
.venv/bin/python scripts/sb3-learn.py 1048576 runs/figures/ppo_bench.zip 2>/dev/null \
  | tee "$OUT/sb3-learn.txt"
$LF drive --model runs/figures/ppo_bench.zip --laps 3 | tee -a "$OUT/sb3-learn.txt"

say "MuJoCo: calibration, and every driver trained in the core driven in MuJoCo (the transfer table)"
$LF calibrate --engine mujoco | tee "$OUT/calibrate-mujoco.txt" | tail -n 20
$LF compare --engine mujoco --hand-speeds recorded --laps 3 \
  $(for s in 0 1 2 3 4; do printf -- '--q-table runs/figures/q%s/q_table.npy ' "$s"; done) \
  $(for s in 0 1 2; do printf -- '--model runs/figures/dqn%s/model.pt ' "$s"; done) \
  --model runs/figures/ppo_bench.zip | tee "$OUT/mujoco-transfer.txt"

say "learning over ROS: ros sim + ros learn, 2000 episodes (needs make ros-deps)"
if command -v roscore > /dev/null; then
  export ROS_HOME=$(mktemp -d) ROS_LOG_DIR=$(mktemp -d) ROS_IP=127.0.0.1
  export ROS_MASTER_URI=http://127.0.0.1:11411
  roscore -p 11411 > /dev/null 2>&1 & core=$!
  sleep 2
  $LF ros sim --use-sim-time > /dev/null 2>&1 & sim=$!
  TIMEFORMAT="ros learn: %R s wall"
  { time $LF ros learn --use-sim-time --episodes 2000 --seed 0 \
      --out runs/figures/ros-learn --log-every 0 | grep "^learned"; } > "$OUT/ros-learn.txt" 2>&1
  kill -TERM $sim 2> /dev/null; wait $sim 2> /dev/null
  kill -TERM $core; wait $core 2> /dev/null
  $LF drive --q-table runs/figures/ros-learn/q_table.npy --laps 3 >> "$OUT/ros-learn.txt"
  cmp runs/figures/ros-learn/q_table.npy runs/figures/q0/q_table.npy \
    && echo "identical to linefollow train --seed 0" >> "$OUT/ros-learn.txt"
  cat "$OUT/ros-learn.txt"
else
  echo "roscore not installed: run make ros-deps" | tee "$OUT/ros-learn.txt"
fi

say "README's results table: each driver in each physics (core, --friction-circle, --engine mujoco)"
for phys in core circle mujoco; do
  case $phys in core) opt=();; circle) opt=(--friction-circle);; mujoco) opt=(--engine mujoco);; esac
  $LF drive --policy hand --laps 3 "${opt[@]}" > "$OUT/hand-$phys.txt"
  $LF drive --policy pid --laps 3 "${opt[@]}" > "$OUT/pid-$phys.txt"
  : > "$OUT/q-$phys.txt"; : > "$OUT/qs-$phys.txt"; : > "$OUT/dqn-$phys.txt"; : > "$OUT/race-$phys.txt"
  for s in 0 1 2 3 4; do
    $LF drive --q-table "runs/figures/q$s/q_table.npy" --laps 3 "${opt[@]}" >> "$OUT/q-$phys.txt"
    $LF drive --q-table "runs/figures/qs6000/seed$s/q_table.npy" --laps 3 "${opt[@]}" >> "$OUT/qs-$phys.txt"
  done
  for s in 0 1 2; do
    $LF drive --model "runs/figures/dqn$s/model.pt" --laps 3 "${opt[@]}" >> "$OUT/dqn-$phys.txt"
    [ -f "runs/figures/race$s/model.pt" ] && \
      $LF drive --model "runs/figures/race$s/model.pt" --laps 3 "${opt[@]}" >> "$OUT/race-$phys.txt"
  done
done

say "README's results table (scripts/readme-table.py), to paste"
.venv/bin/python scripts/readme-table.py "$OUT" | tee "$OUT/readme-table.md"
