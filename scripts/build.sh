#!/usr/bin/env bash
# Configures and builds tele. Usage: scripts/build.sh [BUILD_DIR] [extra cmake args...]
# Defaults: build/, release with debug info, warnings as errors.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-build}
shift || true
generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
source scripts/ccache.sh
cmake -S . -B "$dir" "${generator[@]}" "${ccache_args[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DTELE_WERROR=ON "$@" >/dev/null
cmake --build "$dir" -j2
