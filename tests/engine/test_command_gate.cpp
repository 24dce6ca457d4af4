#include "tele/engine/command_gate.hpp"

#include <doctest/doctest.h>

#include "tele/core/error.hpp"

using namespace tele;

namespace {

Pose at(double x_mm) {
  Pose p;
  p.p = Vec3(0.4 + x_mm * 1e-3, 0.0, 0.2);
  return p;
}

constexpr double kDeadband_m = 0.001;

}  // namespace

TEST_CASE("streaming modes send every tick; the commanded target moves only past the deadband") {
  for (const SyncMode mode : {SyncMode::kOff, SyncMode::kPredictive}) {
    CommandGate gate(mode, kDeadband_m);
    gate.reset(at(0));
    // Tremor inside the deadband: the same target goes out, not a new operation.
    auto d = gate.onTick(at(0.6), 1, 0);
    CHECK(d.send);
    CHECK_FALSE(d.changed);
    CHECK_FALSE(d.gated);
    CHECK(d.target.p.isApprox(at(0).p));
    d = gate.onTick(at(1.5), 2, 0);
    CHECK(d.send);
    CHECK(d.changed);
    CHECK(d.target.p.isApprox(at(1.5).p));
    d = gate.onTick(at(2.0), 3, 0);
    CHECK(d.send);
    CHECK_FALSE(d.changed);
    CHECK(d.target.p.isApprox(at(1.5).p));
    CHECK(gate.refused() == 0);
    CHECK_FALSE(gate.busy());
  }
}

TEST_CASE("blocking: nothing is sent while busy, input is refused and counted, never queued") {
  CommandGate gate(SyncMode::kBlocking, kDeadband_m);
  gate.reset(at(0));
  // Still hand: nothing to send.
  CHECK_FALSE(gate.onTick(at(0.5), 1, 0).send);

  // The first move goes out, gated; the gate is busy until that command's outcome.
  auto d = gate.onTick(at(5), 2, 0);
  REQUIRE(d.send);
  CHECK(d.gated);
  CHECK(d.changed);
  gate.sent(7, 1'000'000);
  CHECK(gate.busy());

  // The hand keeps moving 20 mm while busy: 1 mm deadband steps, each refused once.
  int sent = 0;
  for (int i = 1; i <= 200; ++i) {
    if (gate.onTick(at(5 + 0.1 * i), 2 + i, 6).send) ++sent;  // outcome of an older command
  }
  CHECK(sent == 0);
  CHECK(gate.busy());
  CHECK(gate.refused() >= 18);
  CHECK(gate.refused() <= 20);

  // The outcome of command 7 opens the gate: the hand's pose now goes out, not a queued one.
  d = gate.onTick(at(25), 300, 7);
  REQUIRE(d.send);
  CHECK(d.gated);
  CHECK(d.target.p.isApprox(at(25).p));
  CHECK(gate.timeouts() == 0);
}

TEST_CASE("blocking: a lost outcome ends at the deadline as a timeout") {
  CommandGate gate(SyncMode::kBlocking, kDeadband_m);
  gate.reset(at(0));
  REQUIRE(gate.onTick(at(5), 10, 0).send);
  gate.sent(1, 1000);
  CHECK_FALSE(gate.onTick(at(10), 999, 0).send);
  CHECK(gate.busy());
  const auto d = gate.onTick(at(10), 1000, 0);
  CHECK(d.send);
  CHECK(gate.timeouts() == 1);
}

TEST_CASE("blocking: the outcome comparison survives sequence wrap-around") {
  CommandGate gate(SyncMode::kBlocking, kDeadband_m);
  gate.reset(at(0));
  REQUIRE(gate.onTick(at(5), 1, 0).send);
  gate.sent(2, INT64_MAX);
  CHECK_FALSE(gate.onTick(at(5), 2, 0xFFFFFFF0u).send);  // an outcome from before the wrap
  CHECK(gate.busy());
  CHECK(gate.onTick(at(10), 3, 2).send);
}

TEST_CASE("mode names: each parses back to itself, unknown ones to nothing") {
  CHECK(parseEnum<SyncMode>("off") == SyncMode::kOff);
  CHECK(parseEnum<SyncMode>("blocking") == SyncMode::kBlocking);
  CHECK(parseEnum<SyncMode>("predictive") == SyncMode::kPredictive);
  CHECK(std::string(enumName(SyncMode::kBlocking)) == "blocking");
  CHECK_FALSE(parseEnum<SyncMode>("sometimes").has_value());
  CHECK(std::string(enumName(LinkState::kDown)) == "down");
  CHECK(parseEnum<ThreadingMode>("single") == ThreadingMode::kSingle);
  CHECK(parseEnum<MasterDevice>("pointer") == MasterDevice::kPointer);
  CHECK(std::string(enumName(static_cast<ThreadingMode>(7))) == "?");
  CHECK(enumChoices<SyncMode>() == std::vector<std::string>{"off", "blocking", "predictive"});
}

TEST_CASE("blocking: a command that could not be sent is tried again on the next tick") {
  CommandGate gate(SyncMode::kBlocking, kDeadband_m);
  gate.reset(at(0));
  const auto first = gate.onTick(at(5), 1, 0);
  REQUIRE(first.send);
  CHECK(first.from.p.isApprox(at(0).p));
  gate.unsent(first);
  CHECK_FALSE(gate.busy());
  const auto d = gate.onTick(at(5), 2, 0);
  CHECK(d.send);
  CHECK(d.gated);
}
