#!/usr/bin/env python3
"""Seed corpus for the protocol fuzz targets, captured from real YARP 3.5 traffic.

Starts a private yarpserver and a real `yarp read /sink`, registers `/tap` at a
proxy that forwards every connection to /sink, and has real YARP programs talk to
/tap: `yarp write` over tcp and fast_tcp, `yarp rpc`, `yarp ping` (text), `yarp
connect` (admin), yarpdev's fakeFrameGrabber (images). What each connection sends
is cut into the inputs of each target and written under protocol/fuzz/seeds/:

  codecs/       whole connection streams (first byte: the chunk size the target reads by)
  bottle/       every message's payload
  image_header/ the payloads of image messages
  text/         the lines of text-carrier connections

    tools/capture-yarp-corpus.py          # needs YARP built by .ci/yarp.sh

Run it inside a loopback-only network namespace (unshare --net) to keep the
traffic on this machine; .ci/fuzz does not run it, it uses the committed seeds.
"""

import hashlib
import os
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time

PREFIX = os.environ.get("MIMIC_YARP_PREFIX", "/opt/mimic/yarp-3.5.0")
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "protocol", "fuzz", "seeds")
INDEX_MARK = b"YA\x0a\x00\x00\x00RP"

streams = []
lock = threading.Lock()


def env():
    e = dict(os.environ)
    e["LD_LIBRARY_PATH"] = PREFIX + "/lib"
    e["YARP_DATA_DIRS"] = PREFIX + "/share/yarp"
    e["PATH"] = PREFIX + "/bin:" + e["PATH"]
    return e


def yarp(*args, stdin=None, timeout=20):
    """Runs a yarp command; one that waits for an answer /sink never gives is cut off."""
    try:
        return subprocess.run(["yarp", *args], input=stdin, env=ENV, capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired as e:
        return subprocess.CompletedProcess(e.cmd, -1, e.stdout or b"", e.stderr or b"")


def query(name, tries=100):
    for _ in range(tries):
        out = yarp("name", "query", name).stdout.decode(errors="replace").split()
        if "port" in out:
            return out[out.index("ip") + 1], int(out[out.index("port") + 1])
        time.sleep(0.2)
    sys.exit(f"capture: {name} never registered")


def pump(src, dst, keep):
    while True:
        try:
            data = src.recv(65536)
        except OSError:
            data = b""
        if not data:
            try:
                dst.shutdown(socket.SHUT_WR)
            except OSError:
                pass
            return
        if keep is not None:
            keep.extend(data)
        try:
            dst.sendall(data)
        except OSError:
            return


def proxy(listener, target):
    while True:
        client, _ = listener.accept()
        server = socket.create_connection(target)
        sent = bytearray()
        with lock:
            streams.append(sent)
        threading.Thread(target=pump, args=(client, server, sent), daemon=True).start()
        threading.Thread(target=pump, args=(server, client, None), daemon=True).start()


def messages(stream):
    """The payload blocks of each binary message after the hello."""
    if len(stream) < 12:
        return []
    n = struct.unpack_from("<i", stream, 8)[0]
    at, out = 12 + max(n, 0), []
    while stream[at:at + 8] == INDEX_MARK and at + 18 <= len(stream):
        blocks = stream[at + 8] + stream[at + 9]
        lens = struct.unpack_from("<%di" % blocks, stream, at + 18)
        at += 18 + 4 * blocks
        body = stream[at:at + sum(lens)]
        at += sum(lens)
        # the first block is the port command (and its envelope); the rest the payload
        out.append(bytes(body[lens[0]:]))
    return out


def save(kind, data):
    if not data:
        return
    os.makedirs(os.path.join(OUT, kind), exist_ok=True)
    name = hashlib.sha1(data).hexdigest()[:16]
    with open(os.path.join(OUT, kind, name), "wb") as f:
        f.write(data)


def main():
    global ENV
    conf = tempfile.mkdtemp()
    ENV = env()
    ENV["YARP_CONFIG_HOME"] = conf
    procs = [subprocess.Popen(["yarpserver", "--write"], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        query("/root")
        procs.append(subprocess.Popen(["yarp", "read", "/sink"], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        target = query("/sink")
        listener = socket.socket()
        listener.bind(("127.0.0.1", 0))
        listener.listen(16)
        threading.Thread(target=proxy, args=(listener, target), daemon=True).start()
        yarp("name", "register", "/tap", "tcp", "127.0.0.1", str(listener.getsockname()[1]))
        lines = b'hello 1 -2 2.5 1e300 [ok] "two words" {1 2 255} (nested (list 3)) 3000000000\n"\xc3\xbcn\xc3\xafc\xc3\xb6d\xc3\xa9"\n'
        yarp("write", "/w1", "/tap", stdin=lines)
        yarp("write", "/w2", "fast_tcp://tap", stdin=lines)
        yarp("rpc", "/tap", stdin=b"get info\nset time 2.0\n", timeout=3)
        yarp("ping", "/tap")
        procs.append(subprocess.Popen(["yarp", "write", "/w3"], env=ENV, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        query("/w3")
        yarp("connect", "/w3", "/tap")
        procs[-1].stdin.write(b"1 2 3\n")
        procs[-1].stdin.close()
        procs.append(subprocess.Popen(["yarpdev", "--device", "grabberDual", "--subdevice", "fakeFrameGrabber", "--width", "32", "--height", "24", "--period", "0.05", "--name", "/grabber"], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        query("/grabber")
        yarp("connect", "/grabber", "/tap")
        time.sleep(1.5)
        yarp("disconnect", "/grabber", "/tap")
        time.sleep(1.0)
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
    with lock:
        captured = [bytes(s) for s in streams]
    for s in captured:
        save("codecs", bytes([64]) + s[:1 << 16])
        if s.startswith(b"CONNECT") or s.startswith(b"CONNACK"):
            for line in s.split(b"\n"):
                save("text", line.rstrip(b"\r"))
            continue
        for payload in messages(s)[:8]:
            if payload.startswith(b"\x00\x01\x00\x00\x04\x00\x00\x00\x09\x00\x00\x00mat\x00"):
                save("image_header", payload[:60])
                save("bottle", payload)
            else:
                save("bottle", payload)
    print(f"capture: {len(captured)} connections", file=sys.stderr)
    for kind in sorted(os.listdir(OUT)):
        print(f"  {kind}: {len(os.listdir(os.path.join(OUT, kind)))} seeds", file=sys.stderr)


if __name__ == "__main__":
    main()
