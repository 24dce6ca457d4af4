// Counts the calls of the global operator new in a test executable that links
// tests/support/counting_new.cpp (the tele_counting_new object library): a test takes the count
// before and after the code that must not allocate.
//
//   const long before = tele::test::newCalls();
//   code_under_test();
//   CHECK(tele::test::newCalls() == before);
#pragma once

namespace tele::test {

// operator new calls so far in this process (the array and nothrow forms included).
long newCalls() noexcept;

}  // namespace tele::test
