// Long links as a user runs them: tele-demo over a geostationary hop (250 ms one way) and over
// 1.5 s one way (beyond the Moon's 1.3 s). Each run must sync its clock, measure the FT delay
// and the video latency against the link, complete the scripted pick-and-place through the VR
// sync, and keep the watchdog quiet: delay alone is no fault.
#include <doctest/doctest.h>

#include <filesystem>
#include <string>

#include "demo_command.hpp"
#include "run_command.hpp"
#include "tele/core/metrics_json.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kBin = TELE_APPS_DIR;

// One pick-and-place (operator.repeat = false) at `delay_ms` one way, with video, and the checks.
void longDelayRun(double delay_ms, double duration_s) {
  const std::string dir =
      (fs::temp_directory_path() / ("tele_it_long_delay_" + std::to_string(int(delay_ms))))
          .string();
  fs::remove_all(dir);
  using tele::test::freePort;
  // The watchdog and the FT staleness count from the last arrival, never from the send: with
  // 1 s and 0.5 s (the defaults are 100 and 50 ms, which a sanitizer build's stalls on a busy
  // machine could trip) a link of 1.5 s one way still shows it, since any count from the send
  // would trip at once.
  const tele::CommandResult r = tele::test::run(tele::test::concat(
      tele::test::demoCommand(kBin, dir, delay_ms, freePort(), freePort(), duration_s),
      tele::test::words("--set operator.repeat=false --set video.width=640 --set video.height=480"
                        " --set safety.link_timeout_ms=1000 --set safety.ft_stale_ms=500")));
  INFO(r.output);
  REQUIRE(r.status == tele::ExitStatus::exited(0));
  const auto m = tele::readJsonFile(dir + "/master.json");
  const auto s = tele::readJsonFile(dir + "/slave.json");
  const auto l = tele::readJsonFile(dir + "/link.json");

  // The clock synced through the long round trip, every pong matched to its ping.
  const auto& link = m["link"];
  CHECK(link["clock_synced"] == true);
  CHECK(link["clock_samples"].get<uint64_t>() > 0);
  CHECK(link["pongs_refused"] == 0);
  CHECK(link["state"] == "up");
  const double rtt = link["rtt_ms"].get<double>();
  CHECK(rtt >= 2 * delay_ms);
  CHECK(rtt < 2 * delay_ms + 2 * tele::test::kFtExcessMaxMs);

  // The FT delay is the link's plus the usual excess; nothing lost, nothing faded.
  const auto& ft = m["ft_delay_ms"];
  CHECK(ft["count"].get<uint64_t>() > 0);
  CHECK(ft["p50"].get<double>() >= delay_ms);
  CHECK(ft["p50"].get<double>() < delay_ms + tele::test::kFtExcessMaxMs);
  CHECK(m["ft_samples_lost"] == 0);
  CHECK(m["ft_stale_fades"] == 0);

  // Video crossed the link and its latency was measured against the synced clock.
  const auto& video = m["video_latency_ms"];
  CHECK(m["frames_decoded"].get<uint64_t>() > 0);
  CHECK(video["count"].get<uint64_t>() > 0);
  CHECK(video["p50"].get<double>() >= delay_ms);
  CHECK(video["p50"].get<double>() < delay_ms + tele::test::kVideoLatencyMaxMs);

  // The watching operator finished the pick-and-place: every work waypoint was reached on the
  // display, which the VR sync held to the real arm's motion reports.
  CHECK(m["operator"]["done"] == true);
  CHECK(m["sync"]["motions_completed"].get<uint64_t>() > 0);
  CHECK(m["sync"]["task_time_s"].get<double>() > 0.0);
  CHECK(s["motion_reports_sent"].get<uint64_t>() > 0);

  // Streaming kept the watchdog quiet on both ends: the master never saw the link go down; the
  // slave held the arm at most once, at the end, when the master had stopped first.
  CHECK(m["reanchors"] == 0);
  CHECK(s["watchdog_stops"].get<uint64_t>() <= 1);

  // Both channels' handshakes completed across the round trip.
  CHECK(m["security"]["control"]["established"] == true);
  CHECK(m["security"]["video"]["established"] == true);
  CHECK(m["security"]["auth_rejected"] == 0);
  CHECK(s["security"]["auth_rejected"] == 0);

  // What the emulated link held in flight (bandwidth times delay), reported for the docs.
  const auto& held = l["in_flight"];
  CHECK(held["peak_datagrams"].get<uint64_t>() > 0);
  MESSAGE("delay " << delay_ms << " ms: link held at most " << held["peak_datagrams"]
                   << " datagrams, " << held["peak_bytes"] << " bytes; handshakes "
                   << m["security"]["control"]["sessions"] << " control, "
                   << m["security"]["video"]["sessions"] << " video");
}

}  // namespace

// The pick-and-place takes about 29 s at 250 ms and 34 s at 1.5 s (each work waypoint waits for
// the displayed arm), after two round trips of start-up: the runs leave it half as long again.
TEST_CASE("a geostationary hop, 250 ms one way: synced, measured, the task completed") {
  longDelayRun(250.0, 50.0);
}

TEST_CASE("1.5 s one way: synced, measured, the task completed") {
  longDelayRun(1500.0, 75.0);
}
