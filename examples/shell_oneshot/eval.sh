#!/bin/sh
# A krigopt `--exec-oneshot` evaluator: one process per evaluation.
#
# stdin holds one line, {"trial":7,"replicate":0,"x":[1.5,2.0],"seed":123}; this prints one
# number on stdout: f(x) = sum_i (x_i - 1)^2. Diagnostics go to stderr. A non-zero exit status
# marks the evaluation failed (the engine keeps the last stderr lines in the message).
IFS= read -r line || [ -n "$line" ] || { echo "eval.sh: no input on stdin" >&2; exit 2; }
xs=$(printf '%s\n' "$line" | sed -n 's/.*"x":\[\([^]]*\)\].*/\1/p')
if [ -z "$xs" ]; then
  echo "eval.sh: no \"x\" array in input: $line" >&2
  exit 2
fi
echo "eval.sh: trial ${KRIGOPT_TRIAL:-?} x=[$xs]" >&2
printf '%s\n' "$xs" | awk -F, '{
  s = 0
  for (i = 1; i <= NF; i++) { d = $i - 1; s += d * d }
  printf "%.17g\n", s
}'
