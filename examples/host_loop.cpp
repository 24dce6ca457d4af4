// How an integrator drives tele from a loop of its own (a ros2_control update(), a MuJoCo step
// loop, a vendor haptic SDK's scheduler callback): the engines are started host-driven and the
// integrator's 1 kHz loop calls tick() on each, here both sides in one controller process, the
// slave's cycle first (its arm and sensor), then the master's (the operator's device).
//
// tele makes no periodic thread for either cycle; the receive threads (and video) run as
// threading.mode says (drive.hpp). The loop keeps absolute deadlines, as a real-time loop must.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <thread>

#include "tele/config/profile.hpp"
#include "tele/core/clock.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/slave_engine.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/sim/sim_setup.hpp"

int main() {
  try {
    const std::string keys =
        (std::filesystem::temp_directory_path() / ("tele-host-keys-" + std::to_string(::getpid())))
            .string();
    tele::net::writeKeyDir(keys);
    tele::Profile profile = tele::loadProfile(
        "default", {"link.enabled=false", "net.slave_control_port=0", "video.enabled=false",
                    "realtime.lock_memory=false", "security.key_dir=" + keys});

    tele::SimSlaveDevices slave_devices(profile);
    tele::SlaveEngine slave(profile, slave_devices.mirrored, slave_devices.fts);
    slave.start(tele::Drive::kHost);
    profile.net.slave_control_port = slave.controlPort();
    tele::SimMasterDevices master_devices(profile);
    tele::MasterEngine master(profile, master_devices.op);
    master_devices.op.watch(&master.operatorView());
    master.start(tele::Drive::kHost);

    // The integrator's loop: 3 s at 1 kHz on absolute deadlines.
    constexpr int64_t kPeriodNs = 1'000'000;
    int64_t next = tele::nowNs();
    for (int i = 0; i < 3000; ++i) {
      slave.tick(tele::nowNs());
      (void)master.tick(tele::nowNs());
      next += kPeriodNs;
      std::this_thread::sleep_until(
          std::chrono::steady_clock::time_point(std::chrono::nanoseconds(next)));
    }
    master.stop();
    slave.stop();
    std::filesystem::remove_all(keys);

    const auto m = master.metrics();
    const auto sm = slave.metrics();
    std::cout << "host loop: " << m["haptic_ticks"] << " master ticks, " << sm["control_ticks"]
              << " slave ticks; " << m["ft_samples_received"] << " FT samples, delay p50 "
              << m["ft_delay_ms"]["p50"] << " ms; " << sm["commands_applied"]
              << " commands applied\n";
    // As a test: the force came back and the arm was commanded, from the host's ticks alone.
    const bool ok = m["haptic_ticks"] == 3000 && sm["control_ticks"] == 3000 &&
                    m["ft_samples_received"].get<uint64_t>() > 1000 &&
                    sm["commands_applied"].get<uint64_t>() > 0;
    return ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "host_loop: " << e.what() << "\n";
    return 1;
  }
}
