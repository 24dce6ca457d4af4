#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz, docs/fuzzing.md) with clang, ASan and UBSan in
# build-fuzz/ and runs each for SECONDS (default 60), FUZZ_JOBS (default 2) at a time, on a copy
# of its committed corpus and regression inputs (the committed corpus never grows here). Fails on
# any crash, sanitizer report, leak, failed check or hang; the input that did it is left in
# build-fuzz/fuzz-out/<target>/ (crash-*, leak-*, timeout-*, oom-*) beside the fuzzer's log.
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]   (targets: the names in tests/fuzz/corpus/)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
jobs=${FUZZ_JOBS:-2}
dir=build-fuzz
out=$dir/fuzz-out

generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
source scripts/ccache.sh
cmake -S . -B "$dir" "${generator[@]}" "${ccache_args[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER=clang++ -DTELE_FUZZ=ON -DTELE_BUILD_PERF=OFF >/dev/null
cmake --build "$dir" -j2 --target tele_fuzzers

targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for c in tests/fuzz/corpus/*/; do targets+=("$(basename "$c")"); done
fi

# One target: its corpus and regressions copied to a scratch directory the fuzzer may grow.
run_one() {
  local t=$1 work=$out/$1
  rm -rf "$work"
  mkdir -p "$work/corpus"
  cp tests/fuzz/corpus/"$t"/* "$work/corpus/"
  if [ -d tests/fuzz/regressions/"$t" ]; then
    find tests/fuzz/regressions/"$t" -type f ! -name '.*' -exec cp {} "$work/corpus/" \;
  fi
  local dict=()
  [ -f tests/fuzz/dict/"$t".dict ] && dict=(-dict=tests/fuzz/dict/"$t".dict)
  "$dir/tests/fuzz/${t}_fuzzer" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$work/" "${dict[@]}" "$work/corpus" \
    >"$work/log" 2>&1
}

# Each target's result: its closing figures, or the report and the input that failed.
report() {
  local t=$1 rc=$2 work=$out/$1
  local runs cov
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$work/log" | tail -1)
  cov=$(grep -Eo 'cov: [0-9]+ ft: [0-9]+ corp: [0-9]+' "$work/log" | tail -1)
  if [ "$rc" -eq 0 ]; then
    echo "fuzz $t: ok, ${runs:-?} runs in ${seconds}s, ${cov:-no coverage line}"
    return 0
  fi
  echo "fuzz $t: FAILED (exit $rc) after ${runs:-?} runs; log $work/log"
  local pattern='ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)|runtime error:|fuzz invariant'
  if grep -Eq "$pattern" "$work/log"; then
    grep -E -A40 "$pattern" "$work/log" | head -60
  else
    tail -40 "$work/log"
  fi
  find "$work" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' \
    -o -name 'oom-*' \) -printf 'failing input: %p\n'
  return 1
}

failed=0
for ((i = 0; i < ${#targets[@]}; i += jobs)); do
  batch=("${targets[@]:i:jobs}")
  pids=()
  for t in "${batch[@]}"; do
    if [ ! -x "$dir/tests/fuzz/${t}_fuzzer" ]; then
      echo "fuzz $t: no fuzzer $dir/tests/fuzz/${t}_fuzzer" >&2
      exit 1
    fi
    run_one "$t" &
    pids+=($!)
  done
  for k in "${!batch[@]}"; do
    rc=0
    wait "${pids[$k]}" || rc=$?
    report "${batch[$k]}" "$rc" || failed=1
  done
done
if [ "$failed" -ne 0 ]; then
  echo "fuzzing found a failure: add the input to tests/fuzz/regressions/<target>/ and fix it"
  exit 1
fi
echo "fuzzing: ${#targets[@]} targets, ${seconds}s each, no failure"
