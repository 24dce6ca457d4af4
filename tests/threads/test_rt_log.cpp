#include <doctest/doctest.h>

#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>
#include "wait_for.hpp"

#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/threads/rt_log.hpp"

namespace {

using tele::RtLog;
using tele::RtLogDrain;

// Routes the default spdlog logger into memory for the scope of a test, as "level|message".
class CapturedLog {
 public:
  CapturedLog()
      : sink_(std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(kLines)),
        previous_(spdlog::default_logger()) {
    auto logger = std::make_shared<spdlog::logger>("rt-log-test", sink_);
    logger->set_pattern("%l|%v");
    logger->set_level(spdlog::level::trace);
    spdlog::set_default_logger(logger);
  }
  ~CapturedLog() { spdlog::set_default_logger(previous_); }
  CapturedLog(const CapturedLog&) = delete;
  CapturedLog& operator=(const CapturedLog&) = delete;

  [[nodiscard]] std::vector<std::string> lines() const {
    std::vector<std::string> out;
    for (auto& s : sink_->last_formatted()) {
      while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
      out.push_back(s);
    }
    return out;
  }

 private:
  static constexpr size_t kLines = 4096;
  std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink_;
  std::shared_ptr<spdlog::logger> previous_;
};

using tele::test::waitFor;

}  // namespace

TEST_CASE("rt log: records are drained in order, formatted with their arguments and level") {
  CapturedLog captured;
  RtLog log(16);
  RtLogDrain drain;
  drain.add(log);

  log.info("no arguments");
  log.info("one {}", 1);
  log.warn("two {} {}", 2, 3.5);
  log.info("three {} {} {}", -1, 0.25, 7u);
  log.log(spdlog::level::err, "four {} {} {} {}", 1, 2, 3, 4);
  CHECK(captured.lines().empty());  // nothing is formatted on the logging thread

  drain.drainOnce();
  const std::vector<std::string> expected = {
      "info|no arguments",    "info|one 1",         "warning|two 2 3.5",
      "info|three -1 0.25 7", "error|four 1 2 3 4",
  };
  CHECK(captured.lines() == expected);
  CHECK(log.dropped() == 0);

  drain.drainOnce();  // nothing new
  CHECK(captured.lines().size() == expected.size());
}

TEST_CASE("rt log: a full ring drops records and counts them") {
  CapturedLog captured;
  RtLog log(4);
  for (int i = 0; i < 10; ++i) log.info("record {}", i);
  CHECK(log.dropped() == 6);

  RtLogDrain drain;
  drain.add(log);
  drain.drainOnce();
  // The oldest records are kept; the ones that found the ring full are gone.
  const std::vector<std::string> expected = {"info|record 0", "info|record 1", "info|record 2",
                                             "info|record 3"};
  CHECK(captured.lines() == expected);

  // Draining makes room again.
  log.info("record {}", 10);
  CHECK(log.dropped() == 6);
  drain.drainOnce();
  CHECK(captured.lines().back() == "info|record 10");
}

TEST_CASE("rt log: the drain thread writes the records of several logs") {
  CapturedLog captured;
  constexpr int kPerLog = 200;
  RtLog a(256);
  RtLog b(256);
  RtLogDrain drain;
  drain.add(a);
  drain.add(b);
  drain.start();

  std::thread producer_a([&] {
    for (int i = 0; i < kPerLog; ++i) a.info("a {}", i);
  });
  std::thread producer_b([&] {
    for (int i = 0; i < kPerLog; ++i) b.warn("b {}", i);
  });
  producer_a.join();
  producer_b.join();
  REQUIRE(a.dropped() == 0);
  REQUIRE(b.dropped() == 0);

  CHECK(waitFor([&] { return captured.lines().size() == 2 * kPerLog; }));
  drain.stop();

  // Each log's records keep their order; the two logs may interleave.
  int next_a = 0;
  int next_b = 0;
  bool ordered = true;
  for (const auto& line : captured.lines()) {
    if (line.rfind("info|a ", 0) == 0) {
      ordered = ordered && line == "info|a " + std::to_string(next_a++);
    } else if (line.rfind("warning|b ", 0) == 0) {
      ordered = ordered && line == "warning|b " + std::to_string(next_b++);
    } else {
      ordered = false;
    }
  }
  CHECK(ordered);
  CHECK(next_a == kPerLog);
  CHECK(next_b == kPerLog);
}

TEST_CASE("rt log: stop() drains what is left") {
  CapturedLog captured;
  RtLog log(64);
  RtLogDrain drain;
  drain.add(log);
  drain.start();
  drain.stop();
  log.info("late {}", 42);
  drain.stop();  // idempotent, and drains again
  CHECK(captured.lines() == std::vector<std::string>{"info|late 42"});
}
