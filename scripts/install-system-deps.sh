#!/usr/bin/env bash
# Install the Debian packages the hardware-in-the-loop tests need (docs/protocol.md):
# the AVR toolchain that builds the firmware, simavr that runs it, and the
# Arduino AVR core (arduino-core-avr) with which `make -C firmware/adxl335_stream
# arduino` builds the sketch as the Arduino IDE does; and chromium, the headless
# browser of the operator-view tests (docs/operator-view.md, driven by playwright).
# As root (CI, the team's machines) it installs what is missing; otherwise it
# says what to install.  Under CI a missing package is an error, never a skip.
# With arguments it installs those packages instead (`make bench`: valgrind,
# which benchmarks/bench_instructions.py runs).
set -euo pipefail
PKGS="gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev pkg-config gcc make arduino-core-avr chromium"
if [ "$#" -gt 0 ]; then
    PKGS="$*"
fi
missing=""
for p in $PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -z "$missing" ]; then
    exit 0
fi
if [ "$(id -u)" = "0" ]; then
    echo "installing Debian packages:$missing"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    # shellcheck disable=SC2086
    apt-get install -y -qq --no-install-recommends $missing
else
    echo "missing Debian packages:$missing" >&2
    echo "install them with: sudo apt-get install$missing" >&2
    if [ "${CI:-}" = "true" ]; then
        exit 1
    fi
    echo "(what needs them will fail until they are installed)" >&2
fi
