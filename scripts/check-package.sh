#!/usr/bin/env bash
# Proves that an integrator can use tele as a package (issue 13): installs BUILD_DIR into a
# scratch prefix, builds examples/consumer against it with find_package(tele CONFIG), then builds
# the same consumer with tele as a subproject (add_subdirectory, GUI off), and runs both.
# Usage: scripts/check-package.sh [BUILD_DIR]   (default build/, already built)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
source scripts/ccache.sh

echo "-- installing $build into $scratch/prefix"
cmake --install "$build" --prefix "$scratch/prefix" >/dev/null
test -f "$scratch/prefix/lib/cmake/tele/teleConfig.cmake"
test ! -e "$scratch/prefix/include/tele/config/cli.hpp"  # the apps' command line stays out

echo "-- consumer against the installed package"
cmake -S examples/consumer -B "$scratch/installed" "${generator[@]}" "${ccache_args[@]}" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_PREFIX_PATH="$scratch/prefix" >/dev/null
cmake --build "$scratch/installed" -j2 >/dev/null
"$scratch/installed/embed_engines"

echo "-- consumer with tele as a subproject"
cmake -S examples/consumer -B "$scratch/subproject" "${generator[@]}" "${ccache_args[@]}" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTELE_SOURCE_DIR="$PWD" >/dev/null
cmake --build "$scratch/subproject" -j2 >/dev/null
"$scratch/subproject/embed_engines"
echo "package check passed"
