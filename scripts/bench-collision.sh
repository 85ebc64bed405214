#!/usr/bin/env bash
# Side-by-side: lidarnav collide vs FCL 0.7.0 (Debian libfcl-dev, harness scripts/fcl_bench.cpp)
# on park.bt, same queries, one run, queries/s of the checking loop only (map loading and file
# I/O excluded on both sides).
#  - discrete: the 100 000 poses of test-data/fcl (verdicts compared too);
#  - continuous: the 20 000 motions; lidarnav exact vs FCL's naive 10 samples (its default, which
#    misses collisions) and FCL sampled every 5 mm (on the first 2 000, it is slow).
# Usage: scripts/bench-collision.sh   (LIDARNAV_BIN=... to use a prebuilt binary)
set -eu
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
if ! g++ -O2 -std=c++17 -I/usr/include/eigen3 "$ROOT/scripts/fcl_bench.cpp" -o "$WORK/fcl_bench" -lfcl -lccd -loctomap -loctomath 2>/dev/null; then
  apt-get install -y libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null 2>&1 ||
    { apt-get update >/dev/null && apt-get install -y libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null; }
  g++ -O2 -std=c++17 -I/usr/include/eigen3 "$ROOT/scripts/fcl_bench.cpp" -o "$WORK/fcl_bench" -lfcl -lccd -loctomap -loctomath
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
LN="${LIDARNAV_BIN:-}"
if [ -z "$LN" ]; then
  (cd "$ROOT" && cargo build --release -q -p lidarnav)
  LN="$CARGO_TARGET_DIR/release/lidarnav"
fi
MAP="$ROOT/test-data/fcl/park.bt"
gzip -dc "$ROOT/test-data/fcl/park_small_discrete.txt.gz" | awk '!/^#/{print $2, $3, $4, $5}' > "$WORK/disc.txt"
gzip -dc "$ROOT/test-data/fcl/park_small_continuous.txt.gz" | awk '!/^#/{print $2, $3, $4, $5, $6, $7, 0.3}' > "$WORK/cont.txt"
head -n 2000 "$WORK/cont.txt" > "$WORK/cont2k.txt"

qps() { sed -n 's/.*"queries_per_s": *\([0-9.]*\).*/\1/p' | head -n 1; }
verdicts() { grep -v '^#' "$1" | awk '{print $NF}'; }

echo "== discrete, 100 000 poses, box 0.4 x 0.3 x 0.6"
for run in 1 2 3; do
  f=$("$WORK/fcl_bench" "$MAP" "$WORK/disc.txt" "$WORK/fcl_disc.out" discrete 0.4 0.3 0.6 2>/dev/null | qps)
  l=$("$LN" --json collide "$MAP" --box 0.4 0.3 0.6 --queries "$WORK/disc.txt" -o "$WORK/ln_disc.out" | tr -d '\n' | qps)
  echo "run $run: FCL $f queries/s, lidarnav $l queries/s, speed-up $(awk -v a="$l" -v b="$f" 'BEGIN{printf "%.1f", a/b}')x"
done
echo "verdicts differing: $(paste -d' ' <(verdicts "$WORK/fcl_disc.out") <(verdicts "$WORK/ln_disc.out") | awk '$1!=$2{d++} END{print d+0}')"

echo "== continuous, 20 000 motions"
f10=$("$WORK/fcl_bench" "$MAP" "$WORK/cont.txt" "$WORK/fcl_c10.out" continuous 0.4 0.3 0.6 10 2>/dev/null | qps)
l=$("$LN" --json collide "$MAP" --box 0.4 0.3 0.6 --queries "$WORK/cont.txt" --continuous -o "$WORK/ln_cont.out" | tr -d '\n' | qps)
f5=$("$WORK/fcl_bench" "$MAP" "$WORK/cont2k.txt" "$WORK/fcl_c5.out" continuous 0.4 0.3 0.6 step:0.005 2>/dev/null | qps)
head -n 2000 "$WORK/ln_cont.out" > /dev/null
echo "lidarnav exact: $l motions/s; FCL 10 samples: $f10 motions/s; FCL 5 mm sampling (first 2000): $f5 motions/s"
paste -d' ' <(verdicts "$WORK/fcl_c10.out") <(verdicts "$WORK/ln_cont.out") |
  awk '$1==0 && $2==1 {m++} $2==1 {h++} END {printf "lidarnav collisions %d; FCL at 10 samples calls %d of them free\n", h, m}'
paste -d' ' <(verdicts "$WORK/fcl_c5.out") <(verdicts "$WORK/ln_cont.out" | head -n 2000) |
  awk '$1==1 && $2==0 {m++} $1==1 {h++} $1==0 && $2==1 {e++} END {printf "first 2000: FCL 5 mm finds %d, lidarnav misses %d and finds %d more\n", h, m, e}'
