// tele::FixedRing: the newest values of a fixed capacity, as a history (newest first) and as a
// FIFO, with no allocation after construction.
#include <doctest/doctest.h>

#include "counting_new.hpp"
#include "tele/core/fixed_ring.hpp"

using tele::FixedRing;

TEST_CASE("a fixed ring keeps the newest values and says when it overwrote the oldest") {
  FixedRing<int> r(3);
  CHECK(r.empty());
  CHECK(r.capacity() == 3);
  CHECK(r.push(1));
  CHECK(r.push(2));
  CHECK(r.push(3));
  CHECK(r.full());
  CHECK_FALSE(r.push(4));  // 1 made room
  REQUIRE(r.size() == 3);
  CHECK(r.front() == 2);
  CHECK(r[0] == 2);
  CHECK(r[2] == 4);
  CHECK(r.back() == 4);
  CHECK(r.back(2) == 2);
  r.clear();
  CHECK(r.empty());
  CHECK(r.push(9));
  CHECK(r.front() == 9);
  CHECK(r.back() == 9);
}

TEST_CASE("as a FIFO, a fixed ring pops in push order across the wrap") {
  FixedRing<int> r(4);
  int next_in = 0;
  int next_out = 0;
  for (int round = 0; round < 50; ++round) {
    for (int i = 0; i < 3; ++i) CHECK(r.push(next_in++));
    while (r.size() > 1) {
      CHECK(r.front() == next_out++);
      r.popFront();
    }
  }
  CHECK(r.size() == 1);
  CHECK(r.front() == next_in - 1);
}

TEST_CASE("a fixed ring's storage reads oldest first from where the next push writes") {
  FixedRing<float> r(4);
  r.push(1.0f);
  r.push(2.0f);
  // Unwritten slots lead: 0, 0, 1, 2.
  const float* d = r.data();
  size_t at = r.writeIndex();
  float seen[4];
  for (float& s : seen) {
    s = d[at];
    at = (at + 1) % r.capacity();
  }
  CHECK(seen[0] == 0.0f);
  CHECK(seen[1] == 0.0f);
  CHECK(seen[2] == 1.0f);
  CHECK(seen[3] == 2.0f);
  for (float v : {3.0f, 4.0f, 5.0f}) r.push(v);
  CHECK(d[r.writeIndex()] == 2.0f);  // full: the oldest
}

TEST_CASE("a fixed ring allocates only when it is made") {
  FixedRing<double> r(128);
  const long before = tele::test::newCalls();
  for (int i = 0; i < 10000; ++i) {
    r.push(i);
    if (i % 3 == 0) r.popFront();
  }
  CHECK(tele::test::newCalls() == before);
}
