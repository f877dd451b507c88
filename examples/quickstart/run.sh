#!/usr/bin/env bash
# Quickstart: fit a two-output GP model to generated data with the `gpmpc` tool, predict with
# it, and push an uncertain input through it with each moment method.
#
# usage: examples/quickstart/run.sh BUILD_DIR [--out DIR]
#   BUILD_DIR  a CMake build directory of gpmpc (it holds the `gpmpc` executable)
#   --out DIR  where to write data.csv and model.json (default: BUILD_DIR/quickstart)
set -euo pipefail

usage() { echo "usage: $0 BUILD_DIR [--out DIR]" >&2; exit 2; }
[[ $# -ge 1 ]] || usage
build_dir=$1
shift
out_dir=$build_dir/quickstart
while [[ $# -gt 0 ]]; do
  case $1 in
    --out) [[ $# -ge 2 ]] || usage; out_dir=$2; shift 2 ;;
    --out=*) out_dir=${1#--out=}; shift ;;
    *) usage ;;
  esac
done

gpmpc=$build_dir/gpmpc
if [[ ! -x $gpmpc ]]; then
  echo "$0: no gpmpc executable in '$build_dir' (build the gpmpc_cli target first)" >&2
  exit 2
fi
command -v gawk >/dev/null || { echo "$0: gawk is required (apt-get install gawk)" >&2; exit 2; }
# Resolve paths before changing directory, so relative arguments keep meaning what they meant.
gpmpc=$(cd "$(dirname "$gpmpc")" && pwd)/gpmpc
mkdir -p "$out_dir"
cd "$out_dir"

# Print a command as a user would type it, then run it.
run() {
  echo "\$ gpmpc $*"
  "$gpmpc" "$@"
  echo
}

# 200 points of w = (x1, x2) on [-3, 3] × [-2, 2] and two noisy outputs:
#   y1 = sin(x1) + 0.5 x2 + e1,   y2 = cos(x1 x2) + e2,   e ~ N(0, 0.05²).
# A fixed seed makes every run identical.
gawk -v seed=2023 -v n=200 'BEGIN {
  srand(seed)
  pi = atan2(0, -1)
  print "# quickstart data: y1 = sin(x1) + 0.5 x2 + noise, y2 = cos(x1 x2) + noise"
  print "x1,x2,y1,y2"
  for (i = 0; i < n; i++) {
    x1 = -3 + 6 * rand(); x2 = -2 + 4 * rand()
    # Box-Muller: two standard normal samples from two uniform ones.
    r = sqrt(-2 * log(1 - rand())); a = 2 * pi * rand()
    e1 = 0.05 * r * cos(a); e2 = 0.05 * r * sin(a)
    printf "%.6f,%.6f,%.6f,%.6f\n", x1, x2, sin(x1) + 0.5 * x2 + e1, cos(x1 * x2) + e2
  }
}' > data.csv
echo "wrote $(pwd)/data.csv ($(grep -c '^[-0-9]' data.csv) points)"
echo

run fit --data data.csv --inputs x1,x2 --outputs y1,y2 -o model.json

# At a known input: the truth is y1 = sin(0.5) - 0.15 = 0.329, y2 = cos(-0.15) = 0.989.
run predict --model model.json --at 0.5,-0.3

# The same input, now uncertain: w ~ N((0.5, -0.3), [[0.04, 0.01], [0.01, 0.09]]).
# Exact moment matching (eq. 10), first-order Taylor (eq. 9) and mean equivalence differ in
# how much of the input's uncertainty reaches the outputs' covariance.
for method in exact taylor mean; do
  run moments --model model.json --mean 0.5,-0.3 --cov 0.04,0.01,0.01,0.09 --method "$method"
done

echo "data and model are in $(pwd)"
