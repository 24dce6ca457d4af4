// tele-demo --gui as a user runs it, under the X server that xvfb-run started for this test:
// the window's screenshot, its metrics, and the clear refusals of options that cannot work.
#include <doctest/doctest.h>
#include <stb_image.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "run_command.hpp"
#include "tele/core/metrics_json.hpp"

namespace fs = std::filesystem;
using tele::ExitStatus;
using tele::test::run;

namespace {

const std::string kBin = TELE_APPS_DIR;

// Direct loopback on ports of this test's own.
std::string ports() {
  using tele::test::freePort;
  return " --set net.slave_control_port=" + std::to_string(freePort()) +
         " --set link.master_port=" + std::to_string(freePort()) +
         " --set net.slave_video_port=" + std::to_string(freePort()) +
         " --set link.master_video_port=" + std::to_string(freePort());
}

// Lowest and highest byte value in the rectangle (x, y, w, h) of an RGB image `width` wide.
std::pair<int, int> range(const unsigned char* px, int width, int x, int y, int w, int h) {
  int lo = 255;
  int hi = 0;
  for (int r = y; r < y + h; ++r) {
    for (int i = x * 3; i < (x + w) * 3; ++i) {
      lo = std::min<int>(lo, px[static_cast<size_t>(r) * width * 3 + i]);
      hi = std::max<int>(hi, px[static_cast<size_t>(r) * width * 3 + i]);
    }
  }
  return {lo, hi};
}

}  // namespace

TEST_CASE("tele-demo --gui opens the window, writes the screenshot and reports the window") {
  REQUIRE_MESSAGE(std::getenv("DISPLAY") != nullptr, "run under xvfb-run (ctest does)");
  const fs::path dir = fs::temp_directory_path() / "tele_test_gui_demo";
  fs::remove_all(dir);
  const fs::path shot = dir / "window.png";
  // Under a sanitizer on a busy machine llvmpipe may draw only a few window frames a second: the
  // screenshot at 5 s leaves 5 s for the first camera frame to arrive, and 5 s for the window
  // frame that takes it.
  const auto r =
      run(kBin + "/tele-demo", "--gui --duration 10 --screenshot " + shot.string() +
                                   " --screenshot-after 5 --set video.fps=30 --metrics-dir " +
                                   dir.string() + ports());
  INFO(r.output);
  REQUIRE(r.status == ExitStatus::exited(0));
  CHECK(r.output.find("Window 1920x1080:") != std::string::npos);

  int w = 0;
  int h = 0;
  int n = 0;
  unsigned char* px = stbi_load(shot.c_str(), &w, &h, &n, 3);
  REQUIRE(px != nullptr);
  CHECK(w == 1920);
  CHECK(h == 1080);
  // The camera image (top left, 1280x720 at 1:1) and the joint readout (lower left) are drawn:
  // neither is one flat colour.
  const auto [vlo, vhi] = range(px, w, 0, 0, 1280, 720);
  CHECK(vhi - vlo > 100);
  const auto [jlo, jhi] = range(px, w, 0, 720, 480, 360);
  CHECK(jhi - jlo > 100);
  stbi_image_free(px);

  const auto m = tele::readJsonFile((dir / "master.json").string());
  const auto& win = m["window"];
  MESSAGE("window: " << win["frames"] << " frames, " << win["fps_median"] << " fps median, "
                     << win["video_frames_shown"] << " camera frames shown, renderer "
                     << win["renderer"]);
  // How many frames the window draws in the session is the machine's speed (llvmpipe, under a
  // sanitizer, with other tests running: a few a second); what it must do is draw, show camera
  // frames, at most one new one per window frame, and every one it took from the engine.
  const uint64_t frames = win["frames"].get<uint64_t>();
  const uint64_t shown = win["video_frames_shown"].get<uint64_t>();
  CHECK(frames > 0);
  CHECK(shown > 0);
  CHECK(shown <= frames);
  CHECK(m["video"]["display"]["taken"] == win["video_frames_shown"]);
  CHECK(m["ft_samples_lost"] == 0);
}

TEST_CASE("options that cannot work are refused with one clear line, nothing started") {
  struct Case {
    std::string exe;
    std::string args;
    std::string says;
    bool no_display = false;  // run without DISPLAY in the environment
  };
  const Case cases[] = {
      {"tele-demo", "--gui --duration 2", "DISPLAY is not set", true},
      {"tele-demo", "--gui --headless --duration 2", "exclude each other"},
      {"tele-demo", "--screenshot x.png --duration 2", "--screenshot needs the window"},
      {"tele-demo", "--gui --screenshot x.png --screenshot-after 5 --duration 2",
       "not before the end of the run"},
      {"tele-master", "--set master.device=pointer --duration 1", "add --gui"},
      {"tele-demo", "--set master.device=pointer --duration 2", "add --gui"},
      {"tele-master", "--gui --duration 1", "DISPLAY is not set", true},
      {"tele-demo", "--gui --screenshot /dev/null/x.png --screenshot-after 1 --duration 2",
       "cannot make the directory"},
      {"tele-demo", "--gui --window-fps 0.5 --duration 2", "must be 0 or in 1..1000"},
      {"tele-master", "--set master.device=joystick --duration 1", "master.device"},
  };
  for (const Case& c : cases) {
    CAPTURE(c.exe);
    CAPTURE(c.args);
    CAPTURE(c.no_display);
    tele::EnvChanges env;
    if (c.no_display) env.unset = {"DISPLAY"};
    const auto r = run(kBin + "/" + c.exe, c.args, env);
    CHECK(r.status == ExitStatus::exited(2));
    CHECK(r.output.find(c.says) != std::string::npos);
    CHECK(r.output.find("ready") == std::string::npos);
  }
}
