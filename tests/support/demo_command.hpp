// The tele-demo command line of the integration tests: one run on fresh ports, a link delay
// without jitter, metrics in `dir`; and the bounds its figures are held to.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "run_command.hpp"

namespace tele::test {

// Bounds on delays above the configured link delay: loose enough for a sanitizer build on a busy
// 2-core machine (normally the excess is well under 2 ms), tight enough to show the delay follows
// the link and does not pile up. The link's own delay is a lower bound that always holds.
constexpr double kFtExcessMaxMs = 50.0;
constexpr double kVideoLatencyMaxMs = 1000.0;

// `bin`/tele-demo for `duration_s` over a link of `delay_ms` each way, on the given control ports
// and fresh video ports, as an argument vector for run().
inline std::vector<std::string> demoCommand(const std::string& bin, const std::string& dir,
                                            double delay_ms, uint16_t slave_port,
                                            uint16_t link_port, double duration_s) {
  return {bin + "/tele-demo",
          "--duration",
          std::to_string(duration_s),
          "--metrics-dir",
          dir,
          "--set",
          "link.delay_ms=" + std::to_string(delay_ms),
          "--set",
          "link.jitter_ms=0",
          "--set",
          "net.slave_control_port=" + std::to_string(slave_port),
          "--set",
          "link.master_port=" + std::to_string(link_port),
          "--set",
          "net.slave_video_port=" + std::to_string(freePort()),
          "--set",
          "link.master_video_port=" + std::to_string(freePort())};
}

}  // namespace tele::test
