#!/usr/bin/env bash
# Round-trip latency of YARP's tcp carrier, all four pairings of client and server
# (real YARP or mimic, each speaking `yarp latency-test`'s protocol), in one run, inside a
# loopback-only network namespace, beside the floor measured in the same run: a bare
# loopback TCP round trip between two processes (`mimic-latency round-trip`), and the same on
# one-thread tokio runtimes (`--wait tokio`), the async runtime mimic's ports run on. Prints
# p50/p99 in microseconds per payload size, and each pairing's figures as multiples of the floor.
#
#   tools/yarp-latency-pairs.sh [FRAMES] [SIZES]      # defaults: 1000 "1000 230400 921600"
#
# CPUS="C S" holds every client to CPU C and every server to CPU S (taskset; the floors'
# two processes likewise): "0 0" one core, "0 1" two. Unset, the scheduler places them, and
# on a VM, where a wake-up from another vCPU can cost tens of microseconds, the placement can
# decide the small sizes' figures from one run to the next.
#
# Each client run (one size, one pairing) has a server started for it alone and is bounded
# to LIMIT seconds (default 60), so that a client that hangs costs that size of that pairing
# ("missing" in the table), not the run, and leaves nothing behind for the next size.
#
# Needs root (or user namespaces), YARP built by .ci/yarp.sh and `cargo build --release --workspace`
# (MIMIC_BIN names another folder that holds mimic and mimic-latency).
set -euo pipefail
cd "$(dirname "$0")/.."
frames=${1:-1000}
sizes=${2:-"1000 230400 921600"}
prefix=${MIMIC_YARP_PREFIX:-$(bash .ci/yarp.sh | tail -n 1)}
bin=${MIMIC_BIN:-$PWD/target/release}
mimic=$bin/mimic
latency=$bin/mimic-latency
[ -x "$mimic" ] && [ -x "$latency" ] || { echo "build mimic first: cargo build --release --workspace" >&2; exit 1; }
out=$(mktemp -d)

isolate=(unshare --net)
[ "$(id -u)" -eq 0 ] || isolate=(unshare --net --map-root-user)
cpus=${CPUS:-}
if [ -n "$cpus" ]; then
  read -r cpu_c cpu_s extra <<<"$cpus"
  [[ "$cpu_c" =~ ^[0-9]+$ && "$cpu_s" =~ ^[0-9]+$ && -z "${extra:-}" ]] || { echo "CPUS=\"$cpus\": want two CPU numbers, client then server (CPUS=\"0 1\")" >&2; exit 1; }
  echo "clients on CPU $cpu_c, servers on CPU $cpu_s"
fi
"${isolate[@]}" env TRACE="${TRACE:-}" CPU_C="${cpu_c:-}" CPU_S="${cpu_s:-}" LIMIT="${LIMIT:-60}" PREFIX="$prefix" MIMIC="$mimic" LATENCY="$latency" OUT="$out" FRAMES="$frames" SIZES="$sizes" bash -c '
  set -euo pipefail
  [ -n "${TRACE:-}" ] && set -x
  ip link set lo up
  export LD_LIBRARY_PATH=$PREFIX/lib YARP_DATA_DIRS=$PREFIX/share/yarp YARP_CONFIG_HOME=$OUT/conf
  mkdir -p "$YARP_CONFIG_HOME"
  export PATH=$PREFIX/bin:$PATH
  pin_c=() pin_s=() floor_cpus=()
  if [ -n "$CPU_C" ]; then pin_c=(taskset -c "$CPU_C") pin_s=(taskset -c "$CPU_S") floor_cpus=(--cpus "$CPU_C,$CPU_S"); fi
  yarpserver --write >/dev/null 2>&1 & ns=$!
  sleep 1.5
  for server in yarp mimic; do
    for client in yarp mimic; do
      for size in $SIZES; do
        # a server of its own for each size: a real YARP server left by a client that hung
        # mid-test goes on answering the next client with the payload of the old test
        if [ $server = yarp ]; then "${pin_s[@]}" yarp latency-test --server >/dev/null 2>&1 & else "${pin_s[@]}" "$MIMIC" yarp latency-test --server >/dev/null 2>&1 & fi
        srv=$!
        sleep 1
        if [ $client = yarp ]; then run=("${pin_c[@]}" yarp); else run=("${pin_c[@]}" "$MIMIC" yarp); fi
        # yarp exits -1 after --customtest; a run past LIMIT is killed and its size left missing
        timeout -k 5 "$LIMIT" "${run[@]}" latency-test --client --nframes "$FRAMES" --customtest "($size)" --logfile "$OUT/${client}-${server}_" \
          >>"$OUT/${client}-${server}.log" 2>&1 || true
        kill $srv 2>/dev/null || true; wait $srv 2>/dev/null || true
        sleep 0.5
      done
    done
  done
  kill $ns
  sizes=$(echo $SIZES | tr " " ,)
  timeout -k 5 "$LIMIT" "$LATENCY" round-trip "${floor_cpus[@]}" --frames "$FRAMES" --size "$sizes" --json >"$OUT/floor.json" || true
  timeout -k 5 "$LIMIT" "$LATENCY" round-trip "${floor_cpus[@]}" --wait tokio --frames "$FRAMES" --size "$sizes" --json >"$OUT/floor-tokio.json" || true
'
python3 - "$out" "$sizes" <<'PY'
import sys, os, json, math
out, sizes = sys.argv[1], sys.argv[2].split()
def pct(v, p):
    v = sorted(v); return v[max(0, math.ceil(p * len(v)) - 1)]
figures = {}
for pair in ["yarp-yarp", "mimic-yarp", "yarp-mimic", "mimic-mimic"]:
    for s in sizes:
        try:
            ms = [float(l.split()[0]) for l in open(os.path.join(out, f"{pair}_{s}.txt")) if l.strip()]
            figures[pair, s] = (pct(ms, .5) * 1000, pct(ms, .99) * 1000)
        except (OSError, ValueError, IndexError):
            pass
for floor, name in [("floor", "floor.json"), ("tokio", "floor-tokio.json")]:
    try:
        for l in open(os.path.join(out, name)):
            f = json.loads(l)
            figures[floor, str(f["size"])] = (f["p50_us"], f["p99_us"])
    except (OSError, ValueError, KeyError):
        pass
def table(title, cell):
    print(f"{title:<18}" + "".join(f"{s + ' B p50 / p99':>24}" for s in sizes))
    for pair in ["floor", "tokio", "yarp-yarp", "mimic-yarp", "yarp-mimic", "mimic-mimic"]:
        name = {"floor": "bare tcp (floor)", "tokio": "tokio tcp"}.get(pair, pair.replace("-", " -> "))
        print(f"{name:<18}" + "".join(f"{cell(pair, s):>24}" for s in sizes))
table("us", lambda p, s: f"{figures[p, s][0]:.0f} / {figures[p, s][1]:.0f}" if (p, s) in figures else "missing")
print()
def ratio(p, s, base):
    a, b = figures.get((p, s)), figures.get((base, s))
    return f"{a[0] / b[0]:.2f} / {a[1] / b[1]:.2f}" if a and b else "missing"
table("x floor", lambda p, s: ratio(p, s, "floor"))
print()
print(f"{'mimic -> mimic':<18}" + "".join(f"{ratio('mimic-mimic', s, 'yarp-yarp'):>24}" for s in sizes) + "   x yarp -> yarp")
print(f"{'mimic -> mimic':<18}" + "".join(f"{ratio('mimic-mimic', s, 'tokio'):>24}" for s in sizes) + "   x tokio tcp")
PY
rm -rf "$out"
