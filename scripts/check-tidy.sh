#!/usr/bin/env bash
# Runs clang-tidy (the naming checks of .clang-tidy) over the library, app and example sources,
# using the compile database of a build directory. Usage: scripts/check-tidy.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-build}
mapfile -t files < <(git ls-files 'core/*.cpp' 'threads/*.cpp' 'net/*.cpp' 'drivers/*.cpp' \
  'video/*.cpp' 'config/*.cpp' 'engine/*.cpp' 'gui/*.cpp' 'apps/*.cpp' 'examples/*.cpp')
printf '%s\n' "${files[@]}" | xargs -P 2 -n 4 clang-tidy -p "$dir" --quiet 2>/dev/null
