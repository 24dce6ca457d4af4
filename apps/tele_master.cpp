// tele-master: the master side of a session: the operator's (simulated) haptic device, sending
// commands to the slave and rendering its force-torque samples.
#include <iostream>

#include "app_support.hpp"
#include "tele/config/cli.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/sim_setup.hpp"

int main(int argc, char** argv) {
  tele::StopSignals stop;
  CLI::App app{"tele-master: the master side (haptic device) of a tele-manipulation session",
               "tele-master"};
  tele::CommonArgs args;
  tele::addCommonOptions(app, args);
  double status_period_s = 0.0;
  app.add_option("--status", status_period_s, "Print a status line every S seconds (0: none)")
      ->check(CLI::Range(0.0, 3600.0));
  return tele::runMain(argc, argv, app, [&] {
    const tele::Profile p = args.load();
    if (args.print_profile) {
      std::cout << tele::dumpProfile(p);
      return 0;
    }
    tele::configureLogging(p, "master");
    tele::SimMasterDevices dev(p);
    tele::MasterEngine engine(p, dev.op);
    engine.start();
    std::cout << "tele-master: ready, control port " << engine.controlPort() << std::endl;
    using tele::app::fixed;
    tele::app::runUntilStopped(
        stop, args.duration_s, status_period_s > 0 ? status_period_s : 1.0, [&](double t) {
          if (status_period_s <= 0) return;
          const tele::MasterStatus s = engine.status();
          std::cout << "status: t=" << fixed(t, 1) << "s | FT delay p50 "
                    << fixed(s.ft_delay_ms_p50, 2) << " ms p99 " << fixed(s.ft_delay_ms_p99, 2)
                    << " ms (" << s.ft_samples << " samples) | force " << fixed(s.force_N, 2)
                    << " N | RTT "
                    << (s.clock_synced ? fixed(s.rtt_ms, 2) + " ms" : std::string("-"))
                    << " | link " << s.link_state << " | lost " << s.ft_lost << " | " << s.threading
                    << " | video " << s.frames_decoded << " frames, latency "
                    << fixed(s.video_latency_ms_p50, 1) << " ms"
                    << (s.camera_valid ? " | camera pan " + fixed(s.camera.pan_rad * 57.29578, 1) +
                                             " tilt " + fixed(s.camera.tilt_rad * 57.29578, 1) +
                                             " fov " + fixed(s.camera.hfov_rad * 57.29578, 1) +
                                             (s.camera.follow_hand ? " follow" : "")
                                       : std::string())
                    << std::endl;
        });
    engine.stop();
    const auto m = engine.metrics();
    if (!args.metrics_out.empty()) tele::writeJsonFile(args.metrics_out, m);
    const auto& d = m["ft_delay_ms"];
    std::cout << "summary: FT delay p50 " << fixed(d["p50"].get<double>(), 3) << " ms p99 "
              << fixed(d["p99"].get<double>(), 3) << " ms max " << fixed(d["max"].get<double>(), 3)
              << " ms over " << d["count"] << " samples, lost " << m["ft_samples_lost"]
              << ", haptic wake p99 " << fixed(m["haptic_wake_latency_us"]["p99"].get<double>(), 1)
              << " us" << std::endl;
    return 0;
  });
}
