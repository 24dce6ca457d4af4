#include "tele/sim/bilateral_record.hpp"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <numbers>
#include <sstream>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"

namespace tele {
namespace {

constexpr double kSlowHz = 0.3;        // the hand force's slow part: a 0.3 Hz low-pass
constexpr double kChatterHz = 50.0;    // above: chatter (a passivity controller's, say)
constexpr double kEndS = 0.5;          // the session's end state: its last half second
constexpr double kPressSettleS = 0.5;  // the press window starts this long into the phase
// The settled figures: from this long after the tool's first contact in the press window.
constexpr double kSettledAfterContactS = 2.0;
constexpr double kMinHz = 0.2, kMaxHz = 50.0, kStepHz = 0.05;  // the oscillation's spectrum

// The slave sample at or before t (samples in time order), index hint advanced.
const SlavePortSample* slaveAt(const PortLog<SlavePortSample>& s, int64_t t, size_t& hint) {
  const size_t n = s.count();
  if (n == 0) return nullptr;
  while (hint + 1 < n && s[hint + 1].t_ns <= t) ++hint;
  return &s[hint];
}

// Zero-phase first-order low-pass (forward then backward) of x sampled every dt_s.
std::vector<double> lowPass(const std::vector<double>& x, double dt_s, double hz) {
  std::vector<double> y = x;
  if (y.empty()) return y;
  const double a = 1.0 - std::exp(-2.0 * std::numbers::pi * hz * dt_s);
  for (size_t i = 1; i < y.size(); ++i) y[i] = y[i - 1] + a * (y[i] - y[i - 1]);
  for (size_t i = y.size() - 1; i-- > 0;) y[i] = y[i + 1] + a * (y[i] - y[i + 1]);
  return y;
}

double rms(const std::vector<double>& x) {
  if (x.empty()) return 0.0;
  double s = 0.0;
  for (double v : x) s += v * v;
  return std::sqrt(s / static_cast<double>(x.size()));
}

// The frequency of the largest DFT magnitude of x (sampled every dt_s) in [kMinHz, kMaxHz].
double dominantHz(const std::vector<double>& x, double dt_s) {
  double best = 0.0, best_hz = 0.0;
  for (double hz = kMinHz; hz <= kMaxHz; hz += kStepHz) {
    const double w = 2.0 * std::numbers::pi * hz * dt_s;
    double re = 0.0, im = 0.0;
    for (size_t i = 0; i < x.size(); ++i) {
      re += x[i] * std::cos(w * static_cast<double>(i));
      im -= x[i] * std::sin(w * static_cast<double>(i));
    }
    const double mag = re * re + im * im;
    if (mag > best) {
      best = mag;
      best_hz = hz;
    }
  }
  return best_hz;
}

// Power out of the channel at each port, in the slave's units (the master's force over
// force_scale, its velocity times position_scale).
double masterPower(const Profile& p, const MasterPortSample& a) {
  return a.f_motor_N.dot(a.v_stylus_m_per_s) * p.master.position_scale / p.master.force_scale;
}
double slavePower(const SlavePortSample& b) {
  return -b.f_contact_N.dot(b.v_tool_m_per_s);
}

struct Flow {
  double out = 0.0, in = 0.0;
  void add(double power_W, double dt_s) { (power_W > 0 ? out : in) += std::abs(power_W) * dt_s; }
};

// The press window: from kPressSettleS into the press phase to its end; start < 0 if none.
struct Window {
  int64_t start = -1, end = -1;
};
Window pressWindow(const PortLog<MasterPortSample>& master) {
  Window w;
  for (size_t i = 0; i < master.count(); ++i) {
    if (!master[i].press) continue;
    if (w.start < 0) w.start = master[i].t_ns;
    w.end = master[i].t_ns;
  }
  if (w.start >= 0) w.start += sToNs(kPressSettleS);
  if (w.start >= w.end) w.start = -1;
  return w;
}

double mean(const std::vector<double>& x) {
  double s = 0.0;
  for (double v : x) s += v;
  return x.empty() ? 0.0 : s / static_cast<double>(x.size());
}

// The hand force (along the surface normal) minus its slow part: RMS and dominant frequency.
nlohmann::json oscillationOf(const std::vector<double>& f_hand, double dt_s, const Window& w) {
  const std::vector<double> slow = lowPass(f_hand, dt_s, kSlowHz);
  std::vector<double> fast(f_hand.size());
  for (size_t i = 0; i < f_hand.size(); ++i) fast[i] = f_hand[i] - slow[i];
  const std::vector<double> below = lowPass(f_hand, dt_s, kChatterHz);
  std::vector<double> above(f_hand.size());
  for (size_t i = 0; i < f_hand.size(); ++i) above[i] = f_hand[i] - below[i];
  return {{"press_s", nsToS(w.end - w.start)},
          {"rms_N", rms(fast)},
          {"dominant_hz", dominantHz(fast, dt_s)},
          {"above_50hz_rms_N", rms(above)}};
}

// Force over travel past the surface (N/m), 0 without travel.
double stiffness(const std::vector<double>& f, const std::vector<double>& travel) {
  return mean(travel) > 0 ? mean(f) / mean(travel) : 0.0;
}

// The rendered force in free motion, out of contact (by the slave's log when there is one).
double freeMotionDrag(const PortLog<MasterPortSample>& master,
                      const PortLog<SlavePortSample>* slave) {
  double drag2 = 0.0;
  size_t n = 0, hint = 0;
  for (size_t i = 0; i < master.count(); ++i) {
    if (!master[i].free_motion) continue;
    if (slave != nullptr) {
      const SlavePortSample* b = slaveAt(*slave, master[i].t_ns, hint);
      if (b == nullptr || b->contact) continue;
    }
    drag2 += master[i].f_motor_N.squaredNorm();
    ++n;
  }
  return n > 0 ? std::sqrt(drag2 / static_cast<double>(n)) : 0.0;
}

nlohmann::json header(const Profile& p, const char* side) {
  return {{"side", side},
          {"architecture", enumName(p.control.architecture)},
          {"grip", enumName(p.op.grip)},
          {"surface_stiffness_N_per_m", p.world.surface_stiffness_N_per_m}};
}

// The stylus's height (device frame) at which the tool touches the surface.
double stylusTouchZ(const Profile& p, const Vec3& p_home_base, double surface_z_m) {
  return (surface_z_m + p.world.tip_radius_m - p_home_base.z()) / p.master.position_scale;
}

}  // namespace

nlohmann::json masterPortFigures(const Profile& p, const Vec3& p_home_base, double surface_z_m,
                                 const PortLog<MasterPortSample>& master) {
  const size_t nm = master.count();
  nlohmann::json j = header(p, "master");
  j["home_base_m"] = {p_home_base.x(), p_home_base.y(), p_home_base.z()};
  j["master_samples"] = nm;
  j["dropped"] = master.dropped();
  if (nm < 2) return j;
  Flow f;
  for (size_t i = 1; i < nm; ++i) {
    f.add(masterPower(p, master[i]), nsToS(master[i].t_ns - master[i - 1].t_ns));
  }
  j["energy_J"] = {{"master_port_out", f.out}, {"master_port_in", f.in}};
  j["transparency"] = {{"free_motion_drag_rms_N", freeMotionDrag(master, nullptr)}};
  const Window w = pressWindow(master);
  if (w.start < 0) return j;
  std::vector<double> f_hand, f_motor_z, travel;
  const double z_touch = stylusTouchZ(p, p_home_base, surface_z_m);
  for (size_t i = 0; i < nm; ++i) {
    const MasterPortSample& a = master[i];
    if (a.t_ns < w.start || a.t_ns > w.end) continue;
    f_hand.push_back(a.f_on_hand_N.z());
    f_motor_z.push_back(a.f_motor_N.z());
    travel.push_back(z_touch - a.p_stylus_m.z());
  }
  j["oscillation"] = oscillationOf(f_hand, nsToS(master[1].t_ns - master[0].t_ns), w);
  j["transparency"]["hand_force_mean_N"] = mean(f_hand);
  j["transparency"]["felt_stiffness_N_per_mm"] = stiffness(f_motor_z, travel) * 1e-3;
  return j;
}

nlohmann::json slavePortFigures(const Profile& p, const PortLog<SlavePortSample>& slave) {
  const size_t ns = slave.count();
  nlohmann::json j = header(p, "slave");
  j["slave_samples"] = ns;
  j["dropped"] = slave.dropped();
  if (ns < 2) return j;
  Flow f;
  std::vector<double> force, pen;
  double contact_s = 0.0;
  uint64_t episodes = 0;
  for (size_t i = 1; i < ns; ++i) {
    const SlavePortSample& b = slave[i];
    const double dt = nsToS(b.t_ns - slave[i - 1].t_ns);
    f.add(slavePower(b), dt);
    if (!b.contact) continue;
    if (!slave[i - 1].contact) ++episodes;
    contact_s += dt;
    force.push_back(b.f_contact_N.z());
    pen.push_back(b.penetration_m);
  }
  j["energy_J"] = {{"slave_port_out", f.out}, {"slave_port_in", f.in}};
  // In the operator's units, as the master's felt stiffness: force_scale * position_scale.
  const double k = stiffness(force, pen) * p.master.force_scale * p.master.position_scale;
  j["contact"] = {{"time_s", contact_s},
                  {"episodes", episodes},
                  {"force_mean_N", mean(force)},
                  {"penetration_mean_mm", mean(pen) * 1e3},
                  {"measured_stiffness_N_per_mm", k * 1e-3}};
  return j;
}

nlohmann::json bilateralFigures(const Profile& p, const Vec3& p_home_base, double surface_z_m,
                                const PortLog<MasterPortSample>& master,
                                const PortLog<SlavePortSample>& slave) {
  const double ps = p.master.position_scale, fs = p.master.force_scale;
  const size_t nm = master.count(), ns = slave.count();
  nlohmann::json j = header(p, "both");
  j["home_base_m"] = {p_home_base.x(), p_home_base.y(), p_home_base.z()};
  j["master_samples"] = nm;
  j["slave_samples"] = ns;
  j["dropped"] = master.dropped() + slave.dropped();
  if (nm < 2 || ns < 2) return j;

  // Channel energy: each port's flows integrated over its own ticks; the net generated energy
  // sampled at the master's ticks, and its running maximum.
  Flow fm, fsl;
  double e_gen_max = 0.0;
  size_t si = 0;
  double e_s = 0.0;  // the slave port's net energy out, up to slave sample si
  for (size_t i = 1; i < nm; ++i) {
    const MasterPortSample& a = master[i];
    fm.add(masterPower(p, a), nsToS(a.t_ns - master[i - 1].t_ns));
    while (si + 1 < ns && slave[si + 1].t_ns <= a.t_ns) {
      ++si;
      const double dts = nsToS(slave[si].t_ns - slave[si - 1].t_ns);
      const double pw = slavePower(slave[si]);
      fsl.add(pw, dts);
      e_s += pw * dts;
    }
    e_gen_max = std::max(e_gen_max, fm.out - fm.in + e_s);
  }
  // The slave's samples after the master's last.
  for (++si; si < ns; ++si)
    fsl.add(slavePower(slave[si]), nsToS(slave[si].t_ns - slave[si - 1].t_ns));
  j["energy_J"] = {{"master_port_out", fm.out},
                   {"master_port_in", fm.in},
                   {"slave_port_out", fsl.out},
                   {"slave_port_in", fsl.in},
                   {"generated", fm.out - fm.in + fsl.out - fsl.in},
                   {"generated_max", e_gen_max}};

  const Window w = pressWindow(master);
  if (w.start < 0) return j;
  std::vector<double> f_hand, f_err, travel, f_motor_z, f_slave, pen_slave;
  // The rendered force (the device's, without the stylus's friction) against the scaled
  // measured one; and the same figures once settled (kSettledAfterContactS after first contact).
  std::vector<double> f_err_rendered, s_err, s_motor, s_travel, s_slave, s_pen;
  // The same once settled against the slave's force when the hand's command of that moment got
  // there (one link delay later): the local model's fidelity without the slave's transport lag.
  std::vector<double> s_err_aligned;
  const int64_t cmd_lag = msToNs(p.link.enabled ? p.link.to_slave.delay_ms : 0.0);
  size_t hint_aligned = 0;
  int64_t first_contact = -1;
  // Hysteresis of the rendered force against the stylus's motion once settled, over whole cycles
  // of a dynamic press (operator.push_swing): the net work the hand put into the device per
  // cycle (0 for a spring, > 0 when the force lags the motion: the loop's area) and its share of
  // all the work exchanged.
  double net_in_J = 0.0, exchanged_J = 0.0;
  const MasterPortSample* prev_in_window = nullptr;
  int64_t cycles_from = -1;
  // Whole cycles in what is left of the press after settling.
  const double settled_s =
      nsToS(w.end - w.start) - kSettledAfterContactS;  // at most: contact is within the window
  const double cycles =
      p.op.push_swing > 0.0 ? std::floor(std::max(0.0, settled_s) * p.op.push_hz) : 0.0;
  const int64_t cycles_ns = cycles > 0.0 ? sToNs(cycles / p.op.push_hz) : (w.end - w.start);
  uint64_t losses = 0;
  bool was_contact = false, first = true;
  size_t hint = 0;
  const double z_touch = stylusTouchZ(p, p_home_base, surface_z_m);
  for (size_t i = 0; i < nm; ++i) {
    const MasterPortSample& a = master[i];
    if (a.t_ns < w.start || a.t_ns > w.end) continue;
    const SlavePortSample* b = slaveAt(slave, a.t_ns, hint);
    f_hand.push_back(a.f_on_hand_N.z());
    f_motor_z.push_back(a.f_motor_N.z());
    travel.push_back(z_touch - a.p_stylus_m.z());
    f_err.push_back(a.f_on_hand_N.z() - fs * b->f_contact_N.z());
    f_slave.push_back(b->f_contact_N.z());
    pen_slave.push_back(b->penetration_m);
    f_err_rendered.push_back(a.f_motor_N.z() - fs * b->f_contact_N.z());
    if (first_contact >= 0 && a.t_ns >= first_contact + sToNs(kSettledAfterContactS)) {
      if (cycles_from < 0) cycles_from = a.t_ns;
      if (a.t_ns <= cycles_from + cycles_ns && prev_in_window != nullptr) {
        const double work =
            prev_in_window->f_motor_N.dot(a.p_stylus_m - prev_in_window->p_stylus_m);
        net_in_J -= work;
        exchanged_J += std::abs(work);
      }
      prev_in_window = &a;
    }
    if (first_contact < 0 && b->contact) first_contact = a.t_ns;
    if (first_contact >= 0 && a.t_ns >= first_contact + sToNs(kSettledAfterContactS)) {
      s_err.push_back(f_err_rendered.back());
      s_err_aligned.push_back(a.f_motor_N.z() -
                              fs * slaveAt(slave, a.t_ns + cmd_lag, hint_aligned)->f_contact_N.z());
      s_motor.push_back(a.f_motor_N.z());
      s_travel.push_back(travel.back());
      s_slave.push_back(b->f_contact_N.z());
      s_pen.push_back(b->penetration_m);
    }
    if (!first && was_contact && !b->contact) ++losses;
    was_contact = b->contact;
    first = false;
  }
  j["oscillation"] = oscillationOf(f_hand, nsToS(master[1].t_ns - master[0].t_ns), w);
  j["oscillation"]["contact_losses"] = losses;

  // Transparency: the force on the hand against the scaled measured force; the stiffness felt
  // (hand force over the stylus's travel past the surface) against the slave's measured one
  // (force over penetration), both in the operator's N/mm.
  const double k_felt = stiffness(f_motor_z, travel);
  const double k_meas = stiffness(f_slave, pen_slave) * fs * ps;
  // The slave's tool against the hand's command, delayed by the link's one-way delay.
  const int64_t lag = msToNs(p.link.enabled ? p.link.to_slave.delay_ms : 0.0);
  double pos_err2 = 0.0, end_err = 0.0, press_err = 0.0;
  size_t pos_n = 0, end_n = 0, press_n = 0;
  size_t mi = 0;
  const int64_t end_from = slave[ns - 1].t_ns - sToNs(kEndS);
  for (size_t k = 0; k < ns; ++k) {
    const int64_t t = slave[k].t_ns - lag;
    while (mi + 1 < nm && master[mi + 1].t_ns <= t) ++mi;
    if (master[mi].t_ns > t) continue;
    const Vec3 p_cmd = p_home_base + ps * master[mi].p_stylus_m;
    pos_err2 += (slave[k].p_tool_m - p_cmd).squaredNorm();
    ++pos_n;
    // In contact: how far the tool stays from the hand's command (a passivity controller's hold).
    if (t >= w.start && t <= w.end) {
      press_err += (slave[k].p_tool_m - p_cmd).norm();
      ++press_n;
    }
    // Drift: what the slave and the hand disagree by once both are at rest after the task.
    if (slave[k].t_ns >= end_from) {
      end_err += (slave[k].p_tool_m - p_cmd).norm();
      ++end_n;
    }
  }
  const double k_meas_settled = stiffness(s_slave, s_pen) * fs * ps;
  j["transparency"] = {
      {"force_error_rms_N", rms(f_err)},
      {"rendered_force_error_rms_N", rms(f_err_rendered)},
      {"hysteresis_cycles", cycles},
      {"hysteresis_mJ_per_cycle", net_in_J * 1e3 / std::max(1.0, cycles)},
      {"hysteresis_ratio", exchanged_J > 0.0 ? net_in_J / exchanged_J : 0.0},
      {"settled",
       {{"samples", s_err.size()},
        {"from_first_contact_s", kSettledAfterContactS},
        {"rendered_force_error_rms_N", rms(s_err)},
        {"rendered_force_error_aligned_rms_N", rms(s_err_aligned)},
        {"felt_stiffness_N_per_mm", stiffness(s_motor, s_travel) * 1e-3},
        {"measured_stiffness_N_per_mm", k_meas_settled * 1e-3}}},
      {"hand_force_mean_N", mean(f_hand)},
      {"felt_stiffness_N_per_mm", k_felt * 1e-3},
      {"measured_stiffness_N_per_mm", k_meas * 1e-3},
      {"stiffness_ratio", k_meas > 0 ? k_felt / k_meas : 0.0},
      {"position_error_rms_mm",
       pos_n > 0 ? std::sqrt(pos_err2 / static_cast<double>(pos_n)) * 1e3 : 0.0},
      {"press_position_error_mm",
       press_n > 0 ? press_err / static_cast<double>(press_n) * 1e3 : 0.0},
      {"position_drift_end_mm", end_n > 0 ? end_err / static_cast<double>(end_n) * 1e3 : 0.0},
      {"free_motion_drag_rms_N", freeMotionDrag(master, &slave)}};
  return j;
}

std::string bilateralTraceCsv(const Profile& p, const Vec3& p_home_base,
                              const PortLog<MasterPortSample>& master,
                              const PortLog<SlavePortSample>& slave, size_t every) {
  std::ostringstream out;
  out << "t_s,hand_force_N,contact_force_scaled_N,command_z_mm,tool_z_mm,contact\n";
  const size_t nm = master.count();
  if (nm == 0 || slave.count() == 0) return out.str();
  size_t hint = 0;
  for (size_t i = 0; i < nm; i += std::max<size_t>(1, every)) {
    const MasterPortSample& a = master[i];
    const SlavePortSample* b = slaveAt(slave, a.t_ns, hint);
    const double z_cmd = p_home_base.z() + p.master.position_scale * a.p_stylus_m.z();
    out << nsToS(a.t_ns - master[0].t_ns) << ',' << a.f_on_hand_N.z() << ','
        << p.master.force_scale * b->f_contact_N.z() << ',' << z_cmd * 1e3 << ','
        << b->p_tool_m.z() * 1e3 << ',' << (b->contact ? 1 : 0) << '\n';
  }
  return out.str();
}

namespace {

// One log as CSV: t_ns exactly (an integer), then the sample's fields, full precision.
constexpr const char* kMasterColumns =
    "t_ns,px,py,pz,vx,vy,vz,f_motor_x,f_motor_y,f_motor_z,f_hand_x,f_hand_y,f_hand_z,press,"
    "free_motion";
constexpr const char* kSlaveColumns =
    "t_ns,px,py,pz,vx,vy,vz,f_contact_x,f_contact_y,f_contact_z,penetration,contact";

void put(std::ostream& out, const Vec3& v) {
  out << ',' << v.x() << ',' << v.y() << ',' << v.z();
}

void row(std::ostream& out, const MasterPortSample& a) {
  out << a.t_ns;
  put(out, a.p_stylus_m);
  put(out, a.v_stylus_m_per_s);
  put(out, a.f_motor_N);
  put(out, a.f_on_hand_N);
  out << ',' << (a.press ? 1 : 0) << ',' << (a.free_motion ? 1 : 0) << '\n';
}

void row(std::ostream& out, const SlavePortSample& b) {
  out << b.t_ns;
  put(out, b.p_tool_m);
  put(out, b.v_tool_m_per_s);
  put(out, b.f_contact_N);
  out << ',' << b.penetration_m << ',' << (b.contact ? 1 : 0) << '\n';
}

template <class T>
void writeLog(const std::string& path, const char* columns, const PortLog<T>& log,
              int64_t add_ns = 0) {
  std::ofstream out(path, std::ios::trunc);
  if (!out) throw Error("cannot write the port log '" + path + "'");
  out << std::setprecision(17) << columns << '\n';
  for (size_t i = 0; i < log.count(); ++i) {
    T s = log[i];
    s.t_ns += add_ns;
    row(out, s);
  }
  if (!out) throw Error("cannot write the port log '" + path + "'");
}

// The fields of one line: t_ns, then `n` numbers; false if the line is not that.
bool fields(const std::string& line, int64_t& t_ns, double* x, size_t n) {
  const char* c = line.c_str();
  char* end = nullptr;
  errno = 0;
  t_ns = std::strtoll(c, &end, 10);
  if (end == c || errno != 0) return false;
  for (size_t i = 0; i < n; ++i) {
    if (*end != ',') return false;
    c = end + 1;
    x[i] = std::strtod(c, &end);
    if (end == c || !std::isfinite(x[i])) return false;
  }
  return *end == '\0';
}

Vec3 vec(const double* x) {
  return {x[0], x[1], x[2]};
}

MasterPortSample fromFields(int64_t t, const double* x, const MasterPortSample*) {
  return {t, vec(x), vec(x + 3), vec(x + 6), vec(x + 9), x[12] != 0.0, x[13] != 0.0};
}
constexpr size_t fieldCount(const MasterPortSample*) {
  return 14;
}

SlavePortSample fromFields(int64_t t, const double* x, const SlavePortSample*) {
  return {t, vec(x), vec(x + 3), vec(x + 6), x[9], x[10] != 0.0};
}
constexpr size_t fieldCount(const SlavePortSample*) {
  return 11;
}

template <class T>
std::unique_ptr<PortLog<T>> readLog(const std::string& path, const char* columns) {
  std::ifstream in(path);
  if (!in) throw Error("cannot read the port log '" + path + "'");
  std::string line;
  if (!std::getline(in, line) || line != columns) {
    throw Error("'" + path + "' is not a port log of this side: its first line is not \"" +
                columns + "\"");
  }
  std::vector<T> rows;
  constexpr size_t kN = fieldCount(static_cast<const T*>(nullptr));
  std::array<double, kN> x{};
  for (size_t n = 2; std::getline(in, line); ++n) {
    int64_t t = 0;
    if (!fields(line, t, x.data(), kN)) {
      throw Error("'" + path + "' line " + std::to_string(n) + ": not " + std::to_string(kN + 1) +
                  " comma-separated numbers");
    }
    if (!rows.empty() && t < rows.back().t_ns) {
      throw Error("'" + path + "' line " + std::to_string(n) + ": time goes backwards");
    }
    rows.push_back(fromFields(t, x.data(), static_cast<const T*>(nullptr)));
  }
  auto log = std::make_unique<PortLog<T>>(rows.size());
  for (const T& r : rows) log->push(r);
  return log;
}

}  // namespace

void writePortLogCsv(const std::string& path, const PortLog<MasterPortSample>& log) {
  writeLog(path, kMasterColumns, log);
}
void writePortLogCsv(const std::string& path, const PortLog<SlavePortSample>& log, int64_t add_ns) {
  writeLog(path, kSlaveColumns, log, add_ns);
}
std::unique_ptr<PortLog<MasterPortSample>> readMasterPortLogCsv(const std::string& path) {
  return readLog<MasterPortSample>(path, kMasterColumns);
}
std::unique_ptr<PortLog<SlavePortSample>> readSlavePortLogCsv(const std::string& path) {
  return readLog<SlavePortSample>(path, kSlaveColumns);
}

}  // namespace tele
