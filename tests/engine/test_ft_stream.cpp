// The master's FT stream accounting: what reaches the haptic loop, what the link lost, and a
// restarted slave's new stream.
#include <doctest/doctest.h>

#include "tele/engine/ft_stream.hpp"

using tele::FtStreamAccounting;

namespace {
constexpr int64_t kMs = 1'000'000;
}

TEST_CASE("FT stream: newer samples pass, gaps are lost, late and duplicate ones are refused") {
  FtStreamAccounting s(100 * kMs);
  CHECK(s.accept(10, 1 * kMs));  // the first sample sets the stream's start
  CHECK(s.accept(11, 2 * kMs));
  CHECK(s.accept(14, 3 * kMs));  // 12 and 13 lost
  CHECK(s.lost() == 2);
  CHECK_FALSE(s.accept(12, 4 * kMs));  // late: older than the newest taken
  CHECK_FALSE(s.accept(14, 5 * kMs));  // duplicate
  CHECK(s.outOfOrder() == 2);
  CHECK(s.lost() == 2);  // a late one is not recovered: it was never rendered
  CHECK(s.accepted() == 3);
  CHECK(s.resets() == 0);
}

TEST_CASE("FT stream: an older index after the restart silence starts a new stream") {
  FtStreamAccounting s(100 * kMs);
  for (uint64_t i = 0; i < 5; ++i) CHECK(s.accept(100 + 2 * i, static_cast<int64_t>(i) * kMs));
  CHECK(s.lost() == 4);  // 101, 103, 105, 107
  // Silent for exactly the restart silence: still the old stream, so refused.
  CHECK_FALSE(s.accept(0, 4 * kMs + 100 * kMs));
  // Longer: the slave restarted; the old stream's loss is kept, the new one counts from 0.
  CHECK(s.accept(0, 4 * kMs + 100 * kMs + 1));
  CHECK(s.resets() == 1);
  CHECK(s.accept(2, 200 * kMs));
  CHECK(s.lost() == 5);
  CHECK(s.accepted() == 7);
}
