// Runs the real tele-sweep (which runs tele-demo, which starts tele-slave, tele-link and
// tele-master) on a tiny grid and checks what a user reads: sweep.csv with its columns and one
// row per point with finite FT delays, both figures as well-formed SVG, and bad input refused
// with one line before anything runs.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "run_command.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/tools/sweep_table.hpp"
#include "tele/tools/table.hpp"
#include "xml_check.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kSweep = std::string(TELE_SWEEP_DIR) + "/tele-sweep";

using tele::CommandResult;
using tele::ExitStatus;
using tele::test::freePort;
using tele::test::run;

// Ports of their own, so that other tests' sessions running at the same time do not collide.
std::string portSets() {
  return " --set net.slave_control_port=" + std::to_string(freePort()) +
         " --set net.slave_video_port=" + std::to_string(freePort()) +
         " --set link.master_port=" + std::to_string(freePort()) +
         " --set link.master_video_port=" + std::to_string(freePort());
}

std::vector<std::vector<std::string>> readCsv(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  for (std::string line; std::getline(in, line);) rows.push_back(tele::tools::parseCsvLine(line));
  return rows;
}

std::string readText(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

size_t lineCount(const std::string& s) {
  return static_cast<size_t>(std::count(s.begin(), s.end(), '\n'));
}

}  // namespace

TEST_CASE("tele-sweep runs every point of a tiny grid and writes sweep.csv and both figures") {
  const fs::path out = fs::temp_directory_path() / "tele_it_sweep";
  fs::remove_all(out);
  const CommandResult r = run(kSweep,
                              "--profile default --grid threading.mode=single,multi --grid "
                              "video.fps=2 --duration 2 --repeats 1 --set link.jitter_ms=0" +
                                  portSets() + " --out " + out.string());
  INFO(r.output);
  REQUIRE(r.status == ExitStatus::exited(0));
  // Progress: one line per finished run, with an ETA.
  CHECK(r.output.find("[1/2] p000-single-2_r0: FT delay p50 ") != std::string::npos);
  CHECK(r.output.find("[2/2] p001-multi-2_r0: FT delay p50 ") != std::string::npos);
  CHECK(r.output.find("ETA") != std::string::npos);

  const auto rows = readCsv(out / "sweep.csv");
  REQUIRE(rows.size() == 3);
  const auto& header = rows[0];
  const auto& required = tele::sweep::requiredColumns();
  REQUIRE(header.size() >= required.size());
  CHECK(std::vector<std::string>(header.begin(), header.begin() + required.size()) == required);
  auto col = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    REQUIRE(it != header.end());
    return static_cast<size_t>(it - header.begin());
  };
  auto num = [&](const std::vector<std::string>& row, const std::string& name) {
    const std::string& f = row.at(col(name));
    return f.empty() ? NAN : std::stod(f);
  };
  const char* modes[] = {"single", "multi"};
  for (size_t i = 1; i < rows.size(); ++i) {
    const auto& row = rows[i];
    INFO("row " << i);
    REQUIRE(row.size() == header.size());
    CHECK(row[col("threading")] == modes[i - 1]);
    CHECK(num(row, "fps") == 2);
    CHECK(num(row, "width") == 1280);
    CHECK(num(row, "height") == 720);
    CHECK(num(row, "quality") == 90);
    CHECK(num(row, "repeats") == 1);
    CHECK(num(row, "link_delay_ms") == 5);
    // The FT path works in both modes: finite delays, about the 5 ms link's and not far above
    // it (the excess, well under 2 ms on an idle machine, is the sweep's figure to show; a busy
    // shared one adds to it). The default profile's jitter (sigma 0.5 ms, truncated at 1.5 ms)
    // lets samples through up to 1.5 ms early, and a few seconds of clock sync under load are
    // off by a fraction of that: the link's delay is no lower bound here.
    const double p50 = num(row, "ft_delay_ms_p50");
    const double p99 = num(row, "ft_delay_ms_p99");
    const double max = num(row, "ft_delay_ms_max");
    CHECK(p50 >= 5.0 - 1.5);
    CHECK(p50 < 5.0 + 50.0);
    CHECK(p99 >= p50);
    CHECK(max >= p99);
    CHECK(std::isfinite(max));
    CHECK(num(row, "ft_excess_ms_p50") == doctest::Approx(p50 - 5.0));
    CHECK(num(row, "ft_excess_ms_p99") == doctest::Approx(p99 - 5.0));
    CHECK(std::isfinite(num(row, "haptic_wake_latency_us_p99")));
    CHECK(num(row, "ft_samples_lost") == 0);
    CHECK(fs::exists(out / "runs" / (row[col("point")] + "_r0") / "master.json"));
  }

  // Both figures, well-formed SVG; Figure 9 has a p50 and a p99 line per mode.
  for (const char* name : {"fig8_ft_delay_vs_compression.svg", "fig9_ft_delay_vs_fps.svg"}) {
    INFO(name);
    REQUIRE(fs::exists(out / name));
    const auto x = tele::test::checkXml(readText(out / name));
    INFO(x.error);
    CHECK(x.ok);
    CHECK(x.root == "svg");
  }
  const auto fig9 = tele::test::checkXml(readText(out / "fig9_ft_delay_vs_fps.svg"));
  CHECK(fig9.count("polyline") == 4);
  CHECK(fig9.count("circle") == 4);

  const auto meta = tele::readJsonFile((out / "sweep.json").string());
  CHECK(meta["status"] == "complete");
  CHECK(meta["points"].size() == 2);
  CHECK(meta["repeats"] == 1);
}

TEST_CASE("a bad grid, key, value or setting stops tele-sweep with one line, exit code 2") {
  struct Case {
    std::string args;
    std::string expect;
  };
  const Case cases[] = {
      {"--grid video.fps", "expected key=v1,v2,..."},
      {"--grid video.fps=", "axis 'video.fps' has no values"},
      {"--grid video.fps=1,,2", "has an empty value"},
      {"--grid video.nosuch=1,2", "unknown key 'video.nosuch'"},
      {"--grid video.fps=2,abc", "key 'video.fps' must be a number"},
      {"--grid video.fps=2,100", "out of range"},
      {"--grid threading.mode=single,bogus", "is not one of"},
      {"--grid resolution=1280x720,wide", "resolution 'wide' is not WIDTHxHEIGHT"},
      {"--grid resolution=1281x720", "must be even"},
      {"--grid video.fps=1 --grid video.fps=2", "axis 'video.fps' is given twice"},
      {"--repeats 0", "--repeats must be 1..1000"},
      {"--repeats many", "--repeats"},
      {"--duration 0.1", "--duration must be at least 0.5 s"},
      {"--set sweep.grid=[\"video.fps\"]", "expected key=v1,v2,..."},
      {"--profile nosuchprofile", "unknown profile 'nosuchprofile'"},
  };
  const fs::path out = fs::temp_directory_path() / "tele_it_sweep_bad";
  fs::remove_all(out);
  for (const auto& c : cases) {
    const CommandResult r = run(kSweep, c.args + " --out " + out.string());
    INFO(c.args << " -> " << r.output);
    CHECK(r.status == ExitStatus::exited(2));
    CHECK(r.output.find(c.expect) != std::string::npos);
    CHECK(lineCount(r.output) == 1);
  }
  // A bad point names itself; nothing was started or written.
  const CommandResult r =
      run(kSweep, "--grid video.fps=1,2,99 --grid threading.mode=multi --out " + out.string());
  CHECK(r.output.find("grid point 3/3 (video.fps=99, threading.mode=multi)") != std::string::npos);
  CHECK_FALSE(fs::exists(out));
}

TEST_CASE("--dry-run lists the points and the estimated time, and runs nothing") {
  const fs::path out = fs::temp_directory_path() / "tele_it_sweep_dry";
  fs::remove_all(out);
  const CommandResult r =
      run(kSweep, "--profile sweep-paper --grid video.fps=2,5 --dry-run --out " + out.string());
  INFO(r.output);
  CHECK(r.status == ExitStatus::exited(0));
  // The profile's three axes with fps replaced: 2 x 2 x 5 points of 10 s.
  CHECK(r.output.find("3 axes, 20 points x 1 repeat x 10.0 s = 20 runs") != std::string::npos);
  CHECK(r.output.find("p000-single-2-30  threading.mode=single, video.fps=2, video.quality=30") !=
        std::string::npos);
  CHECK(r.output.find("p019-multi-5-95") != std::string::npos);
  CHECK(r.output.find("estimated total: 20 runs") != std::string::npos);
  CHECK_FALSE(fs::exists(out));
}

TEST_CASE("a run that fails stops the sweep with its log path and a non-zero exit") {
  const fs::path out = fs::temp_directory_path() / "tele_it_sweep_fail";
  fs::remove_all(out);
  // The slave's control port is taken, so tele-slave cannot start.
  asio::io_context io;
  tele::net::UdpChannel squatter(io, "127.0.0.1", 0, "squatter");
  const CommandResult r =
      run(kSweep, "--grid threading.mode=single --duration 1 --set net.slave_control_port=" +
                      std::to_string(squatter.localPort()) + " --set link.master_port=" +
                      std::to_string(freePort()) + " --out " + out.string());
  INFO(r.output);
  CHECK(r.status == ExitStatus::exited(1));
  CHECK(r.output.find("run p000-single_r0 (threading.mode=single) failed: tele-demo exited with "
                      "code 1") != std::string::npos);
  CHECK(r.output.find("log: " + (out / "runs" / "p000-single_r0" / "demo.log").string()) !=
        std::string::npos);
  CHECK(tele::readJsonFile((out / "sweep.json").string())["status"] ==
        "failed: run p000-single_r0");
}
