// tele-link: the link emulator. A UDP relay between master and slave that applies, in each
// direction, delay, jitter, loss, reordering, duplication and a bandwidth cap.
#include <fmt/format.h>

#include <algorithm>
#include <iostream>
#include <thread>

#include "app_support.hpp"
#include "tele/config/cli.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/net/link_emulator.hpp"
#include "tele/threads/realtime.hpp"

int main(int argc, char** argv) {
  tele::StopSignals stop;
  CLI::App app{"tele-link: emulates the wide-area link between master and slave", "tele-link"};
  tele::CommonArgs args;
  tele::addCommonOptions(app, args);
  // Shortcuts for the most used link keys; they act as --set link.KEY=VALUE after the others.
  std::vector<std::pair<std::string, double>> shortcuts = {
      {"delay_ms", -1}, {"jitter_ms", -1}, {"loss", -1}, {"bandwidth_mbps", -1}};
  for (auto& [key, value] : shortcuts) {
    std::string flag = "--" + key;
    std::replace(flag.begin(), flag.end(), '_', '-');
    app.add_option(flag, value, "Same as --set link." + key + "=VALUE");
  }
  return tele::runMain(argc, argv, app, [&] {
    for (const auto& [key, value] : shortcuts) {
      if (value >= 0) args.sets.push_back("link." + key + "=" + fmt::format("{}", value));
    }
    const tele::Profile p = args.load();
    if (args.print_profile) {
      std::cout << tele::dumpProfile(p);
      return 0;
    }
    tele::configureLogging(p, "link");
    tele::net::LinkRelayConfig cfg;
    cfg.bind_host = p.link.host;
    cfg.to_slave = p.link.to_slave;
    cfg.to_master = p.link.to_master;
    cfg.seed = p.link.seed;
    cfg.channels.push_back(
        {"control", p.link.master_port,
         tele::net::resolvePeer(p.net.slave_host, p.net.slave_control_port, "slave"),
         p.link.control_priority});
    if (p.video.enabled) {
      cfg.channels.push_back(
          {"video", p.link.master_video_port,
           tele::net::resolvePeer(p.net.slave_host, p.net.slave_video_port, "slave video")});
    }
    tele::net::LinkRelay relay(cfg);
    const std::vector<int> cpus = tele::effectiveCpus(p, "link");
    std::thread t([&] {
      tele::applyRealtime({"tele-link", p.link.priority, cpus, false});
      relay.run();
    });
    std::cout << "tele-link: ready, master side port " << relay.masterSidePort(0) << ", delay "
              << p.link.to_slave.delay_ms << "/" << p.link.to_master.delay_ms << " ms" << std::endl;
    tele::app::runUntilStopped(stop, args.duration_s, 1.0, nullptr);
    relay.stop();
    t.join();
    const auto m = relay.metrics();
    if (!args.metrics_out.empty()) tele::writeJsonFile(args.metrics_out, m);
    std::cout << "summary: to slave forwarded " << m["to_slave"]["forwarded"] << " of "
              << m["to_slave"]["received"] << ", to master forwarded "
              << m["to_master"]["forwarded"] << " of " << m["to_master"]["received"] << std::endl;
    return 0;
  });
}
