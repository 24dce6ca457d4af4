#include "tele/tools/lockstep.hpp"

#include <algorithm>
#include <cmath>
#include <memory>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/slave_engine.hpp"
#include "tele/net/sim_network.hpp"
#include "tele/sim/sim_setup.hpp"

namespace tele {

Profile lockstepProfile(const Profile& p) {
  Profile q = p;
  q.threading.mode = ThreadingMode::kSingle;
  q.slave.threading.mode = ThreadingMode::kSingle;
  q.video.enabled = false;
  q.security.insecure = true;
  // The in-process network is the link: the master talks to the slave's address directly.
  q.link.enabled = false;
  q.realtime.lock_memory = false;
  q.realtime.cpu_dma_latency_us = -1;
  return q;
}

LockstepResult runLockstep(const Profile& profile, const LockstepOptions& o) {
  if (!(o.duration_s > 0.0)) throw ConfigError("a lockstep session needs a positive duration");
  const Profile p = lockstepProfile(profile);
  // With the link emulator off in the profile, the link is a wire: no delay, nothing lost.
  net::LinkDirectionParams wire;
  wire.delay_ms = 0.0;
  const net::LinkDirectionParams& to_slave = profile.link.enabled ? p.link.to_slave : wire;
  const net::LinkDirectionParams& to_master = profile.link.enabled ? p.link.to_master : wire;

  const int64_t wall0 = monotonicNs();
  VirtualClock clock(o.start_ns);
  ScopedVirtualClock use(clock);
  net::SimNetwork network(to_slave, to_master, p.net.slave_control_port, p.link.seed,
                          p.link.control_priority);

  SimSlaveDevices slave_devices(p);
  SlaveEngine slave(p, slave_devices.mirrored, slave_devices.fts);
  slave.setTransport(network);
  slave.start(Drive::kHost);
  SimMasterDevices master_devices(p);
  // The bilateral logs: every tick of both ports, allocated before the loops start.
  const size_t ticks = static_cast<size_t>(o.duration_s * p.master.haptic_rate_hz) + 1000;
  std::unique_ptr<PortLog<MasterPortSample>> master_log;
  std::unique_ptr<PortLog<SlavePortSample>> slave_log;
  if (o.bilateral) {
    if (slave_devices.physics() == nullptr) {
      throw ConfigError("a bilateral lockstep session needs arm.model = \"mujoco\"");
    }
    // Both ports' logs are compared tick by tick on one clock.
    if (p.slave.clock_offset_ms != 0.0) {
      throw ConfigError("a bilateral lockstep session needs slave.clock_offset_ms = 0");
    }
    master_log = std::make_unique<PortLog<MasterPortSample>>(ticks);
    slave_log = std::make_unique<PortLog<SlavePortSample>>(
        static_cast<size_t>(o.duration_s * p.slave.control_rate_hz) + 1000);
    master_devices.op.record(master_log.get());
    slave_devices.physics()->record(slave_log.get());
  }
  MasterEngine master(p, master_devices.op);
  master_devices.op.watch(&master.operatorView());
  master.setTransport(network);
  master.start(Drive::kHost);

  const auto period = [](double hz) { return static_cast<int64_t>(std::llround(1e9 / hz)); };
  const int64_t master_period = period(p.master.haptic_rate_hz);
  const int64_t slave_period = period(p.slave.control_rate_hz);
  const int64_t end = o.start_ns + sToNs(o.duration_s);
  int64_t next_master = o.start_ns;
  int64_t next_slave = o.start_ns + msToNs(o.slave_phase_ms);
  uint64_t events = 0;
  for (;;) {
    const int64_t t = std::min({next_master, next_slave, network.nextReleaseNs()});
    if (t >= end) break;
    clock.set(t);
    events += network.deliverDue(t);
    if (next_slave <= t) {
      slave_devices.stepWorld(t - o.start_ns);
      slave.tick(t);
      next_slave += slave_period;
      ++events;
    }
    if (next_master <= t) {
      next_master += master_period + master.tick(t);
      ++events;
    }
  }
  clock.set(end);
  master.stop();
  slave.stop();

  LockstepResult r;
  r.master = master.metrics();
  r.slave = slave.metrics();
  r.network = network.metrics();
  if (const MujocoArm* physics = slave_devices.physics()) r.slave["physics"] = physics->json();
  if (o.bilateral) {
    // The surface pressed is the table's top, the base plane z = 0 (WorkCell::standard()), or
    // the block's once it is there.
    const Vec3 home = slave_devices.arm.homePose().p;
    const double surface_z = slave_devices.block_placed ? p.world.block_height_m : 0.0;
    // The user's profile: its link is the one emulated here (p's is off, the network in process
    // being the link), and the figures compare the tool with the command a link delay earlier.
    r.master["bilateral"] = bilateralFigures(profile, home, surface_z, *master_log, *slave_log);
    // The passivity controllers' own figures beside the physical ones (tdpa).
    if (r.master.contains("tdpa")) {
      r.master["bilateral"]["tdpa"] = {{"master", r.master["tdpa"]}, {"slave", r.slave["tdpa"]}};
    }
    r.trace_csv = bilateralTraceCsv(p, home, *master_log, *slave_log);
    if (!o.port_log_dir.empty()) {
      writePortLogCsv(o.port_log_dir + "/master_port.csv", *master_log);
      writePortLogCsv(o.port_log_dir + "/slave_port.csv", *slave_log);
    }
  }
  r.wall_s = nsToS(monotonicNs() - wall0);
  r.events = events;
  const nlohmann::json info = {{"virtual_s", o.duration_s},
                               {"wall_s", r.wall_s},
                               {"speedup", r.wall_s > 0 ? o.duration_s / r.wall_s : 0.0},
                               {"events", events},
                               {"threading", "single"},
                               {"video", false},
                               {"security", "insecure"}};
  r.master["lockstep"] = info;
  r.slave["lockstep"] = info;
  return r;
}

}  // namespace tele
