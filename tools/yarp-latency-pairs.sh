#!/usr/bin/env bash
# Round-trip latency of YARP's tcp carrier, all four pairings of client and server
# (real YARP or mimic, each speaking `yarp latency-test`'s protocol), in one run, inside a
# loopback-only network namespace. Prints p50/p99 in microseconds per payload size.
#
#   tools/yarp-latency-pairs.sh [FRAMES] [SIZES]      # defaults: 1000 "1000 230400 921600"
#
# Each client run (one size, one pairing) is bounded to LIMIT seconds (default 60), so that a
# client that hangs costs that size of that pairing ("missing" in the table), not the run.
#
# Needs root (or user namespaces), YARP built by .ci/yarp.sh and `cargo build --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
frames=${1:-1000}
sizes=${2:-"1000 230400 921600"}
prefix=${MIMIC_YARP_PREFIX:-$(bash .ci/yarp.sh | tail -n 1)}
mimic=$PWD/target/release/mimic
[ -x "$mimic" ] || { echo "build mimic first: cargo build --release" >&2; exit 1; }
out=$(mktemp -d)

isolate=(unshare --net)
[ "$(id -u)" -eq 0 ] || isolate=(unshare --net --map-root-user)
"${isolate[@]}" env TRACE="${TRACE:-}" LIMIT="${LIMIT:-60}" PREFIX="$prefix" MIMIC="$mimic" OUT="$out" FRAMES="$frames" SIZES="$sizes" bash -c '
  set -euo pipefail
  [ -n "${TRACE:-}" ] && set -x
  ip link set lo up
  export LD_LIBRARY_PATH=$PREFIX/lib YARP_DATA_DIRS=$PREFIX/share/yarp YARP_CONFIG_HOME=$OUT/conf
  mkdir -p "$YARP_CONFIG_HOME"
  export PATH=$PREFIX/bin:$PATH
  yarpserver --write >/dev/null 2>&1 & ns=$!
  sleep 1.5
  for server in yarp mimic; do
    for client in yarp mimic; do
      if [ $server = yarp ]; then yarp latency-test --server >/dev/null 2>&1 & else "$MIMIC" yarp latency-test --server >/dev/null 2>&1 & fi
      srv=$!
      sleep 1
      for size in $SIZES; do
        if [ $client = yarp ]; then run=(yarp); else run=("$MIMIC" yarp); fi
        # yarp exits -1 after --customtest; a run past LIMIT is killed and its size left missing
        timeout -k 5 "$LIMIT" "${run[@]}" latency-test --client --nframes "$FRAMES" --customtest "($size)" --logfile "$OUT/${client}-${server}_" \
          >>"$OUT/${client}-${server}.log" 2>&1 || true
      done
      kill $srv 2>/dev/null || true; wait $srv 2>/dev/null || true  # a client that timed out leaves its sizes "missing"
      sleep 0.5
    done
  done
  kill $ns
'
python3 - "$out" "$sizes" <<'PY'
import sys, os
out, sizes = sys.argv[1], sys.argv[2].split()
def pct(v, p):
    v = sorted(v); return v[max(0, int(-(-p * len(v) // 1)) - 1)]
print(f"{'client -> server':<18}" + "".join(f"{s + ' B p50/p99 us':>28}" for s in sizes))
for pair in ["yarp-yarp", "mimic-yarp", "yarp-mimic", "mimic-mimic"]:
    row = f"{pair.replace('-', ' -> '):<18}"
    for s in sizes:
        f = os.path.join(out, f"{pair}_{s}.txt")
        try:
            ms = [float(l.split()[0]) for l in open(f) if l.strip()]
            row += f"{pct(ms, .5) * 1000:>17.0f} /{pct(ms, .99) * 1000:>8.0f}"
        except OSError:
            row += f"{'missing':>28}"
    print(row)
PY
rm -rf "$out"
