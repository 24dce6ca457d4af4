// How an integrator embeds tele: both engines inside one controller process, with the
// integrator's own haptic driver (here a stand-in that traces a circle, as a real driver would
// report the stylus it reads from hardware) and the simulated arm and force-torque sensor.
//
// No globals, no executables: construct the engines with drivers and a profile, start, read
// status while running, stop, read metrics.
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <thread>

#include "tele/config/profile.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/slave_engine.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/sim/sim_setup.hpp"

namespace {

// The integrator's driver: implements the same interface a hardware driver would.
class CircleStylus final : public tele::HapticDevice {
 public:
  // Real-time safe: pure arithmetic.
  tele::HapticSample read(int64_t now_ns) noexcept override {
    if (t0_ns_ < 0) t0_ns_ = now_ns;
    const double t = static_cast<double>(now_ns - t0_ns_) * 1e-9;
    tele::HapticSample s;
    // A 3 cm circle in the horizontal plane, once every 4 s, then 2 cm down.
    s.X_device_stylus.p = tele::Vec3(0.03 * std::sin(t * 1.57), 0.03 * (1 - std::cos(t * 1.57)),
                                     -0.02 * std::min(t / 2.0, 1.0));
    return s;
  }
  tele::DeviceStatus writeForce(const tele::Vec3& f_device_N, int64_t) noexcept override {
    last_force_N_.store(f_device_N.norm(), std::memory_order_relaxed);
    return tele::DeviceStatus::kOk;
  }
  [[nodiscard]] double maxForceN() const noexcept override { return 3.3; }
  [[nodiscard]] double lastForceN() const noexcept { return last_force_N_.load(); }

 private:
  int64_t t0_ns_ = -1;
  std::atomic<double> last_force_N_{0.0};
};

}  // namespace

int main() {
  try {
    // The link is authenticated and encrypted: each side needs its identity and the peer's
    // public key. Both engines run here, so one directory holds all four keys (tele-keygen
    // makes the same); on two machines each keeps its own secret key and the peer's public one.
    const std::string keys =
        (std::filesystem::temp_directory_path() / ("tele-embed-keys-" + std::to_string(::getpid())))
            .string();
    tele::net::writeKeyDir(keys);

    // One profile for both engines: a direct loopback link (no emulator process), any free
    // port for the slave, the master told where it landed.
    tele::Profile profile = tele::loadProfile(
        "default", {"link.enabled=false", "net.slave_control_port=0", "net.slave_video_port=0",
                    "video.width=640", "video.height=480", "realtime.lock_memory=false",
                    "security.key_dir=" + keys});

    tele::SimSlaveDevices slave_devices(profile);
    tele::SlaveEngine slave(profile, slave_devices.mirrored, slave_devices.fts,
                            &slave_devices.camera);
    slave.start();

    profile.net.slave_control_port = slave.controlPort();
    profile.net.slave_video_port = slave.videoPort();
    CircleStylus stylus;
    tele::MasterEngine master(profile, stylus);
    master.start();

    for (int i = 0; i < 6; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      const tele::MasterStatus s = master.status();
      std::cout << "link " << tele::enumName(s.link_state) << ", FT delay p50 " << s.ft_delay_ms_p50
                << " ms, " << s.ft_samples << " samples, force " << stylus.lastForceN() << " N\n";
    }
    master.stop();
    slave.stop();

    const auto m = master.metrics();
    const auto sm = slave.metrics();
    std::cout << "master: " << m["ft_samples_received"] << " FT samples, delay p50 "
              << m["ft_delay_ms"]["p50"] << " ms; slave: " << sm["commands_received"]
              << " commands, " << sm["arm"]["motions"] << " motions; video " << m["frames_decoded"]
              << " frames decoded; security " << m["security"]["mode"].get<std::string>() << "\n";
    std::filesystem::remove_all(keys);
    // The example doubles as a test: it must have moved the arm, carried force back and shown
    // the camera, over the secured link.
    const bool ok =
        m["security"]["mode"] == "secure" && m["ft_samples_received"].get<uint64_t>() > 1000 &&
        sm["commands_applied"].get<uint64_t>() > 100 && sm["arm"]["motions"].get<uint64_t>() >= 1 &&
        m["frames_decoded"].get<uint64_t>() >= 1;
    return ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "embed_engines: " << e.what() << "\n";
    return 1;
  }
}
