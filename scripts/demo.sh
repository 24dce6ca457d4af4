#!/usr/bin/env bash
# Installs the dependencies, builds, and runs the demo session on the embedded default profile:
# simulated operator, arm, force-torque sensor; slave, link emulator and master on loopback; the
# 1000 km link. Extra arguments go to tele-demo (e.g. --duration 60 --set link.jitter_ms=0).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh build
exec build/apps/tele-demo --profile default --duration 20 --metrics-dir out/demo "$@"
