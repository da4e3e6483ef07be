#!/usr/bin/env bash
# Process overhead of `krigopt fit` on the smallest panel set (docs/benchmarks.md, "Surrogate
# accuracy"): N runs each, interleaved, of `krigopt --version` (process start and exit alone),
# `krigopt fit` on branin_d2_n40 with its defaults and with --threads 1, and egobox-gp's whole
# process (n_start 0) on the same files. Prints the median wall time of each (around the process,
# as panel.sh measures it) and the median CPU time (user + system, from the child's rusage).
#
#   bash bench/egobox/overhead.sh [N]       (default 200)
#   KRIGOPT_BASELINE=/path/to/other/krigopt bash bench/egobox/overhead.sh [N]
#
# With KRIGOPT_BASELINE (e.g. main's build), its --version and fit run in the same rounds.
# Then, per panel set, the median CPU and wall time of the whole `krigopt fit` process (and the
# baseline's, and egobox-gp's), N/10 interleaved runs each.
set -euo pipefail
n=${1:-200}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
data=$(mktemp -d)
trap 'rm -rf "$data"' EXIT

cargo build --quiet --release --manifest-path "$root/Cargo.toml" -p krigopt-cli --bin krigopt
cargo build --quiet --release --manifest-path "$here/Cargo.toml"
krigopt=$root/target/release/krigopt
egobox=$here/target/release/egobox-compare
"$krigopt" bench surrogate --write-data "$data" >/dev/null

python3 - "$n" "$data" "$krigopt" "$egobox" "${KRIGOPT_BASELINE:-}" <<'EOF'
import os, statistics as st, subprocess, sys, time
n, data, krigopt, egobox, baseline = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5]
train, test = f"{data}/train_branin_d2_n40.csv", f"{data}/test_branin_d2_n40.csv"
fit = ["fit", "--train", train, "--predict", test, "--out", f"{data}/out.csv"]
commands = [
    ("krigopt --version", [krigopt, "--version"]),
    ("krigopt fit", [krigopt] + fit),
    ("krigopt fit --threads 1", [krigopt] + fit + ["--threads", "1"]),
    ("egobox-gp n_start 0", [egobox, train, test, "0"]),
]
if baseline:
    commands += [
        ("baseline --version", [baseline, "--version"]),
        ("baseline fit", [baseline] + fit),
        ("baseline fit --threads 1", [baseline] + fit + ["--threads", "1"]),
    ]
wall = {name: [] for name, _ in commands}
cpu = {name: [] for name, _ in commands}
for _ in range(n):
    for name, cmd in commands:
        start = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        p.stderr.read()
        _, status, usage = os.wait4(p.pid, 0)
        wall[name].append((time.perf_counter() - start) * 1e3)
        cpu[name].append((usage.ru_utime + usage.ru_stime) * 1e3)
        if status != 0:
            sys.exit(f"{name}: exit status {status}")
print(f"| command ({n} runs each, interleaved) | median wall ms | median CPU ms |")
print("|---|---|---|")
for name, _ in commands:
    print(f"| {name} | {st.median(wall[name]):.2f} | {st.median(cpu[name]):.2f} |")

# Per set: the whole process's CPU time.
sets = sorted(f[len("train_"):-len(".csv")] for f in os.listdir(data) if f.startswith("train_"))
tools = [("krigopt", krigopt)] + ([("baseline", baseline)] if baseline else [])
rounds = max(n // 10, 1)
print()
head = " | ".join(f"{t} CPU ms | {t} wall ms" for t, _ in tools)
print(f"| set ({rounds} runs each, interleaved) | {head} | egobox-gp CPU ms | egobox-gp / krigopt CPU |")
print("|---|" + "---|---|" * len(tools) + "---|---|")
for s in sets:
    tr, te = f"{data}/train_{s}.csv", f"{data}/test_{s}.csv"
    runs = [(t, [b, "fit", "--train", tr, "--predict", te, "--out", f"{data}/out.csv"]) for t, b in tools]
    runs.append(("egobox", [egobox, tr, te, "0"]))
    c = {t: [] for t, _ in runs}
    w = {t: [] for t, _ in runs}
    for _ in range(rounds):
        for t, cmd in runs:
            start = time.perf_counter()
            p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            _, status, usage = os.wait4(p.pid, 0)
            w[t].append((time.perf_counter() - start) * 1e3)
            c[t].append((usage.ru_utime + usage.ru_stime) * 1e3)
    cells = " | ".join(f"{st.median(c[t]):.2f} | {st.median(w[t]):.2f}" for t, _ in tools)
    e, k = st.median(c["egobox"]), st.median(c["krigopt"])
    print(f"| {s} | {cells} | {e:.2f} | {e / k:.1f}× |")
EOF
