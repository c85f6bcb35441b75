#!/usr/bin/env python3
"""Peak RSS of `mimic yarp read` before and after one hostile message: a data
message of 16,000,008 bytes holding a specialised list of 16 million int8 (tag
288), sent over fast_tcp. Prints the reader's VmHWM in MB before and after, and
what it printed on stderr.

    tools/hostile-rss.py [MIMIC_BINARY]     # default target/release/mimic

Needs yarpserver (YARP built by .ci/yarp.sh); run it inside a loopback-only
network namespace (unshare --net) to keep the traffic on this machine.
"""

import os
import socket
import struct
import subprocess
import sys
import tempfile
import time

PREFIX = os.environ.get("MIMIC_YARP_PREFIX", "/opt/mimic/yarp-3.5.0")
MIMIC = sys.argv[1] if len(sys.argv) > 1 else "target/release/mimic"


def hwm_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main():
    env = dict(os.environ, LD_LIBRARY_PATH=PREFIX + "/lib", YARP_CONFIG_HOME=tempfile.mkdtemp())
    env["PATH"] = PREFIX + "/bin:" + env["PATH"]
    server = subprocess.Popen(["yarpserver", "--write"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    reader = None
    try:
        for _ in range(100):
            if subprocess.run([MIMIC, "yarp", "name", "query", "/root"], env=env, capture_output=True).returncode == 0:
                break
            time.sleep(0.2)
        reader = subprocess.Popen([MIMIC, "yarp", "read", "/victim"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        for _ in range(100):
            q = subprocess.run([MIMIC, "yarp", "name", "query", "/victim"], env=env, capture_output=True, text=True)
            if q.returncode == 0:
                words = q.stdout.split()
                addr = (words[words.index("ip") + 1], int(words[words.index("port") + 1]))
                break
            time.sleep(0.2)
        else:
            sys.exit("hostile-rss: /victim never registered")
        time.sleep(0.5)
        before = hwm_mb(reader.pid)
        payload = struct.pack("<ii", 256 + 32, 16_000_000) + b"\x07" * 16_000_000
        command = b"\x00\x00\x00\x00~D\x00\x01"
        index = b"YA\x0a\x00\x00\x00RP" + bytes([2, 1]) + b"\xff" * 8 + struct.pack("<iii", len(command), len(payload), 0)
        name = b"/bomber"
        hello = b"YA\x64\x1e\x00\x00RP" + struct.pack("<i", len(name) + 1) + name + b"\x00"
        s = socket.create_connection(addr)
        s.sendall(hello)
        s.recv(8)
        s.sendall(index + command + payload)
        time.sleep(5)
        after = hwm_mb(reader.pid)
        s.close()
        print(f"mimic yarp read peak RSS: {before:.1f} MB before, {after:.1f} MB after one 16,000,008-byte int8 list")
    finally:
        if reader:
            reader.terminate()
            _, err = reader.communicate(timeout=10)
            lines = [l for l in err.decode(errors="replace").splitlines() if "bomber" in l]
            print("reader said: " + (lines[0] if lines else "(nothing about it)"))
        server.terminate()
        server.wait(timeout=10)


if __name__ == "__main__":
    main()
