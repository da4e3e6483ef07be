#!/usr/bin/env bash
# The surrogate-accuracy panel of docs/benchmarks.md ("Surrogate accuracy"): egobox-gp 0.37 with
# n_start 0 and 10 against `krigopt fit` with its defaults and with `--optimizer boxmin`, whole
# process against whole process (fit, 2000 predictions with variances / MSE), side by side in one
# run, on the ten sets `krigopt bench surrogate --write-data DIR` writes.
#
#   bash bench/egobox/panel.sh [ROUNDS]      (default 3; run from anywhere)
#   KRIGOPT_BASELINE=/path/to/other/krigopt bash bench/egobox/panel.sh [ROUNDS]
#
# Each round runs the four commands on every set, in this order; times are medians over the
# rounds (bash's $EPOCHREALTIME around each process), RMSE and psi come from the first round
# (every command is deterministic). Prints the Markdown table. With KRIGOPT_BASELINE (another
# build of krigopt, e.g. main's), its `fit` with the defaults runs in the same rounds, right
# after this build's: the table gains its time and the time ratio, and the summary says on how
# many sets its RMSE and psi equal this build's to the bit (the printed shortest round-trip
# digits).
set -euo pipefail
rounds=${1:-3}
baseline=${KRIGOPT_BASELINE:-}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
data=$(mktemp -d)
trap 'rm -rf "$data"' EXIT

cargo build --quiet --release --manifest-path "$root/Cargo.toml" -p krigopt-cli --bin krigopt
cargo build --quiet --release --manifest-path "$here/Cargo.toml"
krigopt=$root/target/release/krigopt
egobox=$here/target/release/egobox-compare
"$krigopt" bench surrogate --write-data "$data" >/dev/null
sets=$(cd "$data" && ls train_*.csv | sed 's/^train_//; s/\.csv$//')

# One line per command and round: set, tool, round, ms, rmse, psi
run() { # set tool round cmd...
  local set=$1 tool=$2 round=$3
  shift 3
  local start=$EPOCHREALTIME
  local err
  err=$("$@" 2>&1 >/dev/null) || { echo "$set $tool $round nan nan nan"; return; }
  local end=$EPOCHREALTIME
  local rmse psi
  rmse=$(echo "$err" | sed -n 's/^.*rmse[^0-9-]*\([0-9.eE+-]*\).*$/\1/p' | head -1)
  psi=$(echo "$err" | sed -n 's/^psi *= *//p' | head -1)
  echo "$set $tool $round $(echo "($end - $start) * 1000" | bc -l) ${rmse:-nan} ${psi:-nan}"
}

for round in $(seq "$rounds"); do
  for s in $sets; do
    tr="$data/train_$s.csv"
    te="$data/test_$s.csv"
    run "$s" egobox0 "$round" "$egobox" "$tr" "$te" 0
    run "$s" egobox10 "$round" "$egobox" "$tr" "$te" 10
    run "$s" krigopt "$round" "$krigopt" fit --train "$tr" --predict "$te" --out "$data/out.csv"
    if [ -n "$baseline" ]; then
      run "$s" baseline "$round" "$baseline" fit --train "$tr" --predict "$te" --out "$data/out.csv"
    fi
    run "$s" boxmin "$round" "$krigopt" fit --train "$tr" --predict "$te" --out "$data/out.csv" --optimizer boxmin
  done
done | python3 -c '
import math, statistics as st, sys, collections
rows = [l.split() for l in sys.stdin if l.strip()]
ms = collections.defaultdict(list); first = {}; text = {}
order = []
for s, tool, rnd, t, rmse, psi in rows:
    if s not in order: order.append(s)
    ms[(s, tool)].append(float(t))
    if rnd == "1": first[(s, tool)] = (float(rmse), float(psi)); text[(s, tool)] = (rmse, psi)
base = any(tool == "baseline" for _, tool in ms)
extra = " ms baseline | baseline / krigopt time |" if base else ""
print("| set | RMSE egobox n_start 0 | RMSE egobox n_start 10 | RMSE krigopt fit (default) | RMSE --optimizer boxmin | krigopt / best egobox | psi default | psi boxmin | ms egobox 0 | ms egobox 10 | ms krigopt | ms boxmin | egobox 0 / krigopt time |" + extra)
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if base else ""))
ratios, speed, wins, psi_ok = [], [], 0, 0
base_speed, base_same = [], 0
for s in order:
    e0, e10, k, b = (first[(s, t)] for t in ("egobox0", "egobox10", "krigopt", "boxmin"))
    best = min(e0[0], e10[0])
    r = k[0] / best
    ratios.append(r); wins += r <= 1.0
    psi_ok += k[1] <= b[1] * (1 + 1e-12)
    t0, t10, tk, tb = (st.median(ms[(s, tool)]) for tool in ("egobox0", "egobox10", "krigopt", "boxmin"))
    speed.append(t0 / tk)
    tail = ""
    if base:
        tbase = st.median(ms[(s, "baseline")])
        base_speed.append(t0 / tbase)
        base_same += text[(s, "baseline")] == text[(s, "krigopt")]
        tail = f" {tbase:.1f} | {tbase / tk:.2f}× |"
    print(f"| {s} | {e0[0]:.4g} | {e10[0]:.4g} | {k[0]:.4g} | {b[0]:.4g} | {r:.3f} | {k[1]:.6g} | {b[1]:.6g} | {t0:.1f} | {t10:.1f} | {tk:.1f} | {tb:.1f} | {speed[-1]:.1f}× |" + tail)
gm = lambda v: math.exp(sum(map(math.log, v)) / len(v))
print()
print(f"geometric mean of RMSE krigopt / best egobox: {gm(ratios):.3f}; krigopt at most the best egobox on {wins} of {len(order)} sets")
print(f"psi of the default at most that of boxmin on {psi_ok} of {len(order)} sets")
print(f"whole process, egobox n_start 0 / krigopt fit: geometric mean {gm(speed):.1f}×, min {min(speed):.1f}×")
if base:
    print(f"whole process, egobox n_start 0 / baseline fit: geometric mean {gm(base_speed):.1f}×, min {min(base_speed):.1f}×")
    print(f"RMSE and psi of the baseline equal those of this build to the bit on {base_same} of {len(order)} sets")
'
