#!/usr/bin/env bash
# Usage: compare.sh REF_DIR NEW_DIR
# Byte comparison of two output trees of outputs.sh. Every file must be identical
# except the records of wall time and load, which are compared after removing them:
#  - timing.md / timing_last.md (wall times, load averages, the command line): skipped;
#  - runs/**/seed*.json: compared with the "wall_time" field deleted (jq);
#  - *.stdout summaries and calibrate's summary.json: compared with wall-time fields deleted;
#  - calibrate's search/journal.jsonl (wall_time, elapsed deleted) and search/trials.csv (the
#    wall_time column deleted); search/checkpoint.bin (binary, holds elapsed times): skipped;
#  - *.stderr (progress lines with seconds) and times.txt: skipped.
set -uo pipefail
REF="$1"; NEW="$2"; status=0
cd "$REF"
mapfile -t files < <(find . -type f | sort)
cd - >/dev/null
n_same=0; n_norm=0; n_skip=0
for f in "${files[@]}"; do
  a="$REF/$f"; b="$NEW/$f"
  if [[ ! -f "$b" ]]; then echo "MISSING in new: $f"; status=1; continue; fi
  case "$f" in
    */timing.md|*/timing_last.md|*.stderr|*.time|./times.txt|*/search/timing*) n_skip=$((n_skip+1)); continue;;
    */seed*.json)
      if ! cmp -s <(jq -S 'del(.wall_time)' "$a") <(jq -S 'del(.wall_time)' "$b"); then echo "DIFFERS (runs json, wall_time removed): $f"; status=1; else n_norm=$((n_norm+1)); fi; continue;;
    */journal.jsonl)
      if ! cmp -s <(jq -cS 'del(.wall_time, .elapsed)' "$a") <(jq -cS 'del(.wall_time, .elapsed)' "$b"); then echo "DIFFERS (journal, wall_time/elapsed removed): $f"; status=1; else n_norm=$((n_norm+1)); fi; continue;;
    */trials.csv)
      cut_wall() { python3 -c 'import csv,sys; r=list(csv.reader(open(sys.argv[1]))); i=r[0].index("wall_time"); [print(",".join(x[:i]+x[i+1:])) for x in r]' "$1"; }
      if ! cmp -s <(cut_wall "$a") <(cut_wall "$b"); then echo "DIFFERS (trials.csv, wall_time column removed): $f"; status=1; else n_norm=$((n_norm+1)); fi; continue;;
    */checkpoint.bin) n_skip=$((n_skip+1)); continue;;
    *.stdout|*/summary.json)
      filt='walk(if type == "object" then with_entries(select(.key | test("wall|_time$|^out_dir$") | not)) else . end)'
      if ! cmp -s <(jq -S "$filt" "$a") <(jq -S "$filt" "$b"); then echo "DIFFERS (summary, wall times removed): $f"; diff <(jq -S "$filt" "$a") <(jq -S "$filt" "$b") | head -5; status=1; else n_norm=$((n_norm+1)); fi; continue;;
  esac
  if cmp -s "$a" "$b"; then n_same=$((n_same+1)); else echo "DIFFERS: $f"; status=1; fi
done
# Files only in the new tree.
( cd "$NEW" && find . -type f | sort ) | while read -r f; do [[ -f "$REF/$f" ]] || echo "EXTRA in new: $f"; done
echo "identical bytes: $n_same files; identical after removing wall-time fields: $n_norm; skipped (timing records): $n_skip"
exit $status
