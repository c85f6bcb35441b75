#!/usr/bin/env bash
# What the tests need from the machine, installed when it is missing: the Debian packages
# (iproute2 and util-linux for the tests' network namespaces, strace to kill a process at one
# exact system call; OpenCV 4 and libclang for the
# `opencv` feature), then the real YARP 3.5 built once into a prefix outside the checkout
# (.ci/yarp.sh). Installing needs root; without it, a missing part stops here with the command
# that installs it. Prints the YARP prefix last.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v ip >/dev/null 2>&1 || missing+=(iproute2)
command -v unshare >/dev/null 2>&1 || missing+=(util-linux)
command -v strace >/dev/null 2>&1 || missing+=(strace)
command -v pkg-config >/dev/null 2>&1 || missing+=(pkg-config)
pkg-config --exists opencv4 2>/dev/null || missing+=(libopencv-dev)
ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1 || missing+=(clang libclang-dev)
if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo ".ci/deps.sh: missing ${missing[*]}: install them as root (apt-get install ${missing[*]}) and run again" >&2
    exit 1
  fi
  echo ".ci/deps.sh: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
fi
for tool in cargo rustc python3 unshare ip strace pkg-config; do
  command -v "$tool" >/dev/null 2>&1 || { echo ".ci/deps.sh: required tool '$tool' is missing" >&2; exit 1; }
done
pkg-config --exists opencv4 || { echo ".ci/deps.sh: OpenCV 4 is still missing after the install" >&2; exit 1; }
bash .ci/yarp.sh | tail -n 1
