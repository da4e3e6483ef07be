#!/usr/bin/env bash
# The `krigopt fit` speed comparison of the README ("Kriging benchmark"): egobox-gp 0.37's fit
# (its own timer) against `krigopt fit`'s whole process on the same n = 150, d = 5 data, run
# interleaved so that both see the same state of a noisy machine.
#
#   bash bench/egobox/compare.sh [ROUNDS]      (default 21; run from anywhere)
#
# Each round runs, in this order: egobox-compare; `krigopt fit` with theta searched on one and
# two threads; `krigopt fit` with theta fixed at the searched value (one Cholesky, no search), on
# one and two threads; `krigopt --version`; /bin/true. Whole-process times come from bash's
# $EPOCHREALTIME around each command (no extra process in the timed span). Prints medians and
# the median of each round's ratio egobox fit / krigopt.
set -euo pipefail
rounds=${1:-21}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
data=$(mktemp -d)
trap 'rm -rf "$data"' EXIT

cargo build --quiet --release --manifest-path "$root/Cargo.toml" -p krigopt-cli
cargo build --quiet --release --manifest-path "$here/Cargo.toml"
krigopt=$root/target/release/krigopt
egobox=$here/target/release/egobox-compare
"$krigopt" bench kriging --repeats 1 --write-data "$data" >/dev/null 2>&1
args=(--train "$data/train_150.csv" --predict "$data/predict_150.csv" --out "$data/out.csv")
theta=$("$krigopt" fit "${args[@]}" 2>&1 >/dev/null | sed -n 's/^theta  = //p' | tr -d ' ')

ms() { # whole-process milliseconds of one command, output discarded
  local start=$EPOCHREALTIME
  "$@" >/dev/null 2>&1
  local end=$EPOCHREALTIME
  echo "($end - $start) * 1000" | bc -l
}

for _ in $(seq "$rounds"); do
  fit=$("$egobox" "$data/train_150.csv" "$data/predict_150.csv" 2>&1 | sed -n 's/^fit \([0-9.]*\) ms.*/\1/p')
  echo "$fit" \
    "$(ms "$krigopt" fit "${args[@]}" --threads 1)" \
    "$(ms "$krigopt" fit "${args[@]}" --threads 2)" \
    "$(ms "$krigopt" fit "${args[@]}" --threads 1 --theta "$theta")" \
    "$(ms "$krigopt" fit "${args[@]}" --threads 2 --theta "$theta")" \
    "$(ms "$krigopt" --version)" \
    "$(ms /bin/true)"
done | python3 -c '
import statistics as st, sys
rows = [list(map(float, line.split())) for line in sys.stdin]
names = ["egobox-gp fit (its own timer)",
         "`krigopt fit`, theta searched, `--threads 1`",
         "`krigopt fit`, theta searched, `--threads 2`",
         "`krigopt fit`, theta fixed (`--theta`), `--threads 1`",
         "`krigopt fit`, theta fixed (`--theta`), `--threads 2`",
         "`krigopt --version`",
         "`/bin/true`"]
print(f"{len(rows)} interleaved rounds; whole processes unless stated\n")
print("| | median ms | min ms | egobox fit / this, median of rounds |")
print("|---|---|---|---|")
for j, name in enumerate(names):
    col = [r[j] for r in rows]
    ratio = "" if j == 0 else "%.2f×" % st.median(r[0] / r[j] for r in rows)
    print(f"| {name} | {st.median(col):.2f} | {min(col):.2f} | {ratio} |")
'
