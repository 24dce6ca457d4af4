#!/usr/bin/env bash
# Runs clang-tidy (the naming checks of .clang-tidy) over the library, app, tool and example
# sources, using the compile database of a build directory. Usage: scripts/check-tidy.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-build}
mapfile -t files < <(git ls-files 'core/*.cpp' 'process/*.cpp' 'threads/*.cpp' 'net/*.cpp' \
  'drivers/*.cpp' 'arm/*.cpp' 'sim/*.cpp' 'video/*.cpp' 'config/*.cpp' 'engine/*.cpp' \
  'gui/*.cpp' 'apps/*.cpp' 'tools/*.cpp' 'examples/*.cpp')
printf '%s\n' "${files[@]}" | xargs -P 2 -n 4 clang-tidy -p "$dir" --quiet 2>/dev/null
