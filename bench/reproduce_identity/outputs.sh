#!/usr/bin/env bash
# Usage: outputs.sh BIN_DIR OUT_DIR [quick full calib calibset pidset]
# (BIN_DIR holds a krigopt binary and libkrigopt_microgrid.so; compare two trees with compare.sh.)
# Used to check that a change leaves the reproduction bit-identical: build the old and the new
# binary, run this with each into two folders, then `compare.sh OLD NEW`.
# Runs the reproduction commands with the krigopt binary in BIN_DIR (the microgrid plugin
# found through KRIGOPT_PLUGIN_PATH=BIN_DIR, as `run --plugin microgrid` finds it) into OUT_DIR,
# and records each command's wall, user and system time in OUT_DIR/times.txt.
set -euo pipefail
BIN="$1/krigopt"; OUT="$2"; shift 2
WHICH="${*:-quick full calib calibset pidset}"
mkdir -p "$OUT"
export KRIGOPT_PLUGIN_PATH="$(dirname "$BIN")"
# times.txt: name, wall s, user s, sys s (GNU time).
t() { local name="$1"; shift; /usr/bin/time -o "$OUT/$name.time" -f "%e %U %S" "$BIN" "$@" > "$OUT/$name.stdout" 2> "$OUT/$name.stderr"; echo "$name $(cat "$OUT/$name.time")" >> "$OUT/times.txt"; }
for w in $WHICH; do case $w in
  quick) t quick reproduce all --out "$OUT/quick" --runs 2 --budget 60 --initial 20 --repeats 2 --realizations 10 --workers 2 ;;
  full)  t full  reproduce all --out "$OUT/full" --runs 1 --workers 2 ;;
  calib) t calib reproduce calibrate --out "$OUT/calib" --calib-budget 30 --calib-initial 26 --calib-realizations 2 --runs 1 --budget 12 --initial 10 --repeats 2 --realizations 10 --workers 2 ;;
  calibset) t calibset reproduce calibrate --out "$OUT/calibset" --calib-budget 36 --calib-initial 26 --calib-realizations 2 --runs 2 --budget 12 --initial 10 --repeats 1 --realizations 10 --workers 2 --set t_end=30 --set t_cost=20 ;;
  pidset) t pidset reproduce all --out "$OUT/pidset" --controllers pid --runs 2 --budget 40 --initial 15 --repeats 3 --realizations 10 --workers 2 --set fo_integral=integer_times_ora --set T_fc=0.3 ;;
esac; done
