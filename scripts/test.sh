#!/usr/bin/env bash
# Installs the dependencies, builds with warnings as errors, and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh build
cd build
ctest -j2 --output-on-failure --timeout 600
