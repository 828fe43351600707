#!/usr/bin/env bash
# Cold and warm `ehss reproduce` (the defaults), a baseline and this checkout interleaved, each
# pair in a fresh NUMBA_CACHE_DIR; wall seconds, then the CPU seconds (user + sys, both processes
# of a cold run) and the load average. Usage (a baseline worktree, e.g. of 99b1a2a):
#   git worktree add /tmp/base 99b1a2a
#   bash benchmarks/bench_coldstart.sh /tmp/base/src src [ROUNDS]   # appends to coldstart.log
set -u
BASE=$(realpath "$1"); NEW=$(realpath "$2"); ROUNDS=${3:-2}
PY=${PYTHON:-python3}; LOG=${LOG:-coldstart.log}
run() {  # label src
  local nc out s e rc phase cpu
  nc=$(mktemp -d); out=$(mktemp -d); cpu=$(mktemp)
  for phase in cold warm; do
    s=$(date +%s.%N)
    (cd "$out" && NUMBA_CACHE_DIR=$nc PYTHONPATH=$2 /usr/bin/time -o "$cpu" -f '%U %S' \
      timeout 900 "$PY" -c \
      'import sys; from ehss.cli.main import main; sys.exit(main())' \
      reproduce --out "$out/r" --overwrite -q >/dev/null 2>&1)
    rc=$?; e=$(date +%s.%N)
    echo "$1 $phase rc=$rc $(echo "$e - $s" | bc) s cpu=$(awk '{print $1 + $2}' "$cpu") s" \
      "load=$(cut -d' ' -f1 /proc/loadavg)" >> "$LOG"
  done
  rm -rf "$nc" "$out" "$cpu"
}
for _ in $(seq "$ROUNDS"); do run base "$BASE"; run new "$NEW"; done
cat "$LOG"
