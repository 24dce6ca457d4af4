#include "tele/config/profile.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <variant>

#define TOML_EXCEPTIONS 1
#include <toml++/toml.h>

#include "tele/config/motion_model_file.hpp"
#include "tele/core/error.hpp"
#include "tele/threads/realtime.hpp"
#include "toml_text_check.hpp"

namespace tele {

// Generated at configure time from config/profiles/*.toml.
extern const std::vector<std::pair<std::string, std::string>>& embeddedProfiles();

namespace {

using Value = std::variant<double, int64_t, bool, std::string, std::array<double, 3>,
                           std::vector<std::string>>;

enum class Kind { kDouble, kInt, kBool, kString, kVec3, kCpuList, kStringList };

const char* kindName(Kind k) {
  switch (k) {
    case Kind::kDouble: return "a number";
    case Kind::kInt: return "an integer";
    case Kind::kBool: return "true or false";
    case Kind::kString: return "a string";
    case Kind::kVec3: return "an array of three numbers";
    case Kind::kCpuList: return "a CPU list string such as \"0\" or \"0-1\"";
    case Kind::kStringList: return "an array of strings";
  }
  return "?";
}

struct KeyDef {
  std::string key;
  Kind kind;
  double min = -INFINITY;
  double max = INFINITY;
  std::vector<std::string> choices;  // for strings: allowed values (empty: any)
  std::function<void(Profile&, const Value&)> set;
  std::function<std::string(const Profile&)> show;
};

std::string showDouble(double v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  std::string s = os.str();
  if (s.find_first_of(".eE") == std::string::npos && std::isfinite(v)) s += ".0";
  return s;
}
std::string showVec3(const std::array<double, 3>& a) {
  return "[" + showDouble(a[0]) + ", " + showDouble(a[1]) + ", " + showDouble(a[2]) + "]";
}
std::string showCpus(const std::vector<int>& c) {
  std::string s;
  for (size_t i = 0; i < c.size(); ++i) s += (i ? "," : "") + std::to_string(c[i]);
  return detail::tomlQuote(s);
}

// Schema builders: each binds a key to a field reached by a getter lambda.
template <typename F>
KeyDef num(std::string key, double lo, double hi, F field) {
  return KeyDef{std::move(key),
                Kind::kDouble,
                lo,
                hi,
                {},
                [field](Profile& p, const Value& v) { field(p) = std::get<double>(v); },
                [field](const Profile& p) { return showDouble(field(const_cast<Profile&>(p))); }};
}
template <typename F>
KeyDef integer(std::string key, double lo, double hi, F field) {
  return KeyDef{
      std::move(key),
      Kind::kInt,
      lo,
      hi,
      {},
      [field](Profile& p, const Value& v) {
        using T = std::remove_reference_t<decltype(field(p))>;
        field(p) = static_cast<T>(std::get<int64_t>(v));
      },
      [field](const Profile& p) { return std::to_string(field(const_cast<Profile&>(p))); }};
}
template <typename F>
KeyDef boolean(std::string key, F field) {
  return KeyDef{std::move(key),
                Kind::kBool,
                0,
                1,
                {},
                [field](Profile& p, const Value& v) { field(p) = std::get<bool>(v); },
                [field](const Profile& p) {
                  return std::string(field(const_cast<Profile&>(p)) ? "true" : "false");
                }};
}
template <typename F>
KeyDef text(std::string key, std::vector<std::string> choices, F field) {
  return KeyDef{
      std::move(key),
      Kind::kString,
      0,
      0,
      std::move(choices),
      [field](Profile& p, const Value& v) { field(p) = std::get<std::string>(v); },
      [field](const Profile& p) { return detail::tomlQuote(field(const_cast<Profile&>(p))); }};
}
// A closed set: the enum's names are the choices (config/include/tele/config/modes.hpp).
template <typename F>
KeyDef choice(std::string key, F field) {
  using E = std::remove_reference_t<decltype(field(std::declval<Profile&>()))>;
  const std::string name = key;
  return KeyDef{std::move(key),
                Kind::kString,
                0,
                0,
                enumChoices<E>(),
                [field, name](Profile& p, const Value& v) {
                  const std::optional<E> e = parseEnum<E>(std::get<std::string>(v));
                  if (!e) throw ConfigError(name + ": '" + std::get<std::string>(v) + "' unknown");
                  field(p) = *e;
                },
                [field](const Profile& p) {
                  return detail::tomlQuote(enumName(field(const_cast<Profile&>(p))));
                }};
}
template <typename F>
KeyDef vec3(std::string key, double lo, double hi, F field) {
  return KeyDef{
      std::move(key),
      Kind::kVec3,
      lo,
      hi,
      {},
      [field](Profile& p, const Value& v) { field(p) = std::get<std::array<double, 3>>(v); },
      [field](const Profile& p) { return showVec3(field(const_cast<Profile&>(p))); }};
}
template <typename F>
KeyDef cpus(const std::string& key, F field) {
  return KeyDef{key,
                Kind::kCpuList,
                0,
                0,
                {},
                [key, field](Profile& p, const Value& v) {
                  field(p) = parseCpuList(std::get<std::string>(v), "key '" + key + "'");
                },
                [field](const Profile& p) { return showCpus(field(const_cast<Profile&>(p))); }};
}

template <typename F>
KeyDef strings(std::string key, F field) {
  return KeyDef{
      std::move(key),
      Kind::kStringList,
      0,
      0,
      {},
      [field](Profile& p, const Value& v) { field(p) = std::get<std::vector<std::string>>(v); },
      [field](const Profile& p) {
        std::string s = "[";
        for (const auto& e : field(const_cast<Profile&>(p))) {
          s += (s.size() > 1 ? ", " : "") + detail::tomlQuote(e);
        }
        return s + "]";
      }};
}

// The link keys exist three times: [link] sets both directions, [link.to_slave] and
// [link.to_master] one each.
void addLinkDirectionKeys(std::vector<KeyDef>& s, const std::string& prefix, bool to_slave,
                          bool to_master) {
  using D = net::LinkDirectionParams;
  auto both = [to_slave, to_master](double D::*m) {
    return [=](Profile& p) -> double& {
      if (to_slave && to_master) {
        // [link] keys write both; the getter shows the to_slave copy.
        return p.link.to_slave.*m;
      }
      return to_slave ? p.link.to_slave.*m : p.link.to_master.*m;
    };
  };
  struct Item {
    const char* name;
    double D::*m;
    double lo, hi;
  };
  const Item items[] = {
      {"delay_ms", &D::delay_ms, 0, 10000},
      {"jitter_ms", &D::jitter_ms, 0, 1000},
      {"loss", &D::loss, 0, 1},
      {"loss_burst", &D::loss_burst, 1, 1e4},
      {"reorder", &D::reorder, 0, 1},
      {"reorder_ms", &D::reorder_ms, 0, 10000},
      {"duplicate", &D::duplicate, 0, 1},
      {"bandwidth_mbps", &D::bandwidth_mbps, 0, 100000},
      {"burst_kb", &D::burst_kb, 1, 1e6},
      {"queue_kb", &D::queue_kb, 1, 1e7},
  };
  for (const auto& it : items) {
    KeyDef k = num(prefix + it.name, it.lo, it.hi, both(it.m));
    if (to_slave && to_master) {
      const auto m = it.m;
      k.set = [m](Profile& p, const Value& v) {
        p.link.to_slave.*m = std::get<double>(v);
        p.link.to_master.*m = std::get<double>(v);
      };
    }
    s.push_back(std::move(k));
  }
}

const std::vector<KeyDef>& schema() {
  static const std::vector<KeyDef> s = [] {
    std::vector<KeyDef> k;
    k.push_back(text(
        "profile.name", {}, [](Profile & p) -> auto& { return p.profile.name; }));
    k.push_back(integer(
        "profile.version", 1, 1000000, [](Profile & p) -> auto& { return p.profile.version; }));
    k.push_back(text(
        "profile.description", {}, [](Profile & p) -> auto& { return p.profile.description; }));

    k.push_back(boolean(
        "link.enabled", [](Profile & p) -> auto& { return p.link.enabled; }));
    k.push_back(text(
        "link.host", {}, [](Profile & p) -> auto& { return p.link.host; }));
    k.push_back(integer(
        "link.master_port", 1, 65535, [](Profile & p) -> auto& { return p.link.master_port; }));
    k.push_back(integer(
        "link.master_video_port", 1, 65535,
        [](Profile & p) -> auto& { return p.link.master_video_port; }));
    k.push_back(integer(
        "link.seed", 0, 9.007e15, [](Profile & p) -> auto& { return p.link.seed; }));
    k.push_back(integer(
        "link.priority", 0, 99, [](Profile & p) -> auto& { return p.link.priority; }));
    k.push_back(cpus(
        "link.cpus", [](Profile & p) -> auto& { return p.link.cpus; }));
    k.push_back(boolean(
        "link.control_priority", [](Profile & p) -> auto& { return p.link.control_priority; }));
    addLinkDirectionKeys(k, "link.", true, true);
    addLinkDirectionKeys(k, "link.to_slave.", true, false);
    addLinkDirectionKeys(k, "link.to_master.", false, true);

    k.push_back(text(
        "net.slave_host", {}, [](Profile & p) -> auto& { return p.net.slave_host; }));
    k.push_back(integer(
        "net.slave_control_port", 0, 65535,
        [](Profile & p) -> auto& { return p.net.slave_control_port; }));
    k.push_back(text(
        "net.master_host", {}, [](Profile & p) -> auto& { return p.net.master_host; }));
    k.push_back(integer(
        "net.master_control_port", 0, 65535,
        [](Profile & p) -> auto& { return p.net.master_control_port; }));
    k.push_back(integer(
        "net.slave_video_port", 0, 65535,
        [](Profile & p) -> auto& { return p.net.slave_video_port; }));
    k.push_back(integer(
        "net.master_video_port", 0, 65535,
        [](Profile & p) -> auto& { return p.net.master_video_port; }));
    k.push_back(num(
        "net.heartbeat_ms", 1, 10000, [](Profile & p) -> auto& { return p.net.heartbeat_ms; }));
    k.push_back(num(
        "net.clock_sync_ms", 10, 60000, [](Profile & p) -> auto& { return p.net.clock_sync_ms; }));

    k.push_back(num(
        "safety.link_timeout_ms", 5, 60000,
        [](Profile & p) -> auto& { return p.safety.link_timeout_ms; }));
    k.push_back(num(
        "safety.ft_stale_ms", 1, 60000, [](Profile & p) -> auto& { return p.safety.ft_stale_ms; }));
    k.push_back(vec3(
        "safety.workspace_min_m", -10, 10,
        [](Profile & p) -> auto& { return p.safety.workspace_min_m; }));
    k.push_back(vec3(
        "safety.workspace_max_m", -10, 10,
        [](Profile & p) -> auto& { return p.safety.workspace_max_m; }));
    k.push_back(num(
        "safety.max_hand_speed_m_per_s", 0.001, 10,
        [](Profile & p) -> auto& { return p.safety.max_hand_speed_m_per_s; }));
    k.push_back(num(
        "safety.max_joint_speed_rad_per_s", 0.001, 100,
        [](Profile & p) -> auto& { return p.safety.max_joint_speed_rad_per_s; }));
    k.push_back(num(
        "safety.contact_stop_N", 0.1, 10000,
        [](Profile & p) -> auto& { return p.safety.contact_stop_N; }));

    k.push_back(boolean(
        "realtime.enforce", [](Profile & p) -> auto& { return p.realtime.enforce; }));
    k.push_back(boolean(
        "realtime.lock_memory", [](Profile & p) -> auto& { return p.realtime.lock_memory; }));
    k.push_back(integer(
        "realtime.cpu_dma_latency_us", -1, 100000,
        [](Profile & p) -> auto& { return p.realtime.cpu_dma_latency_us; }));

    k.push_back(choice(
        "threading.mode", [](Profile & p) -> auto& { return p.threading.mode; }));
    k.push_back(integer(
        "threading.time_slice_us", 0, 1000000,
        [](Profile & p) -> auto& { return p.threading.time_slice_us; }));
    k.push_back(cpus(
        "threading.cpus", [](Profile & p) -> auto& { return p.threading.cpus; }));
    k.push_back(integer(
        "threading.haptic_priority", 0, 99,
        [](Profile & p) -> auto& { return p.threading.haptic_priority; }));
    k.push_back(integer(
        "threading.receive_priority", 0, 99,
        [](Profile & p) -> auto& { return p.threading.receive_priority; }));
    k.push_back(integer(
        "threading.video_priority", 0, 99,
        [](Profile & p) -> auto& { return p.threading.video_priority; }));
    k.push_back(integer(
        "threading.render_priority", 0, 99,
        [](Profile & p) -> auto& { return p.threading.render_priority; }));
    k.push_back(integer(
        "threading.decode_priority", 0, 99,
        [](Profile & p) -> auto& { return p.threading.decode_priority; }));

    k.push_back(boolean(
        "video.enabled", [](Profile & p) -> auto& { return p.video.enabled; }));
    k.push_back(integer(
        "video.width", 16, 3840, [](Profile & p) -> auto& { return p.video.width; }));
    k.push_back(integer(
        "video.height", 16, 2160, [](Profile & p) -> auto& { return p.video.height; }));
    k.push_back(num(
        "video.fps", 0.5, 60, [](Profile & p) -> auto& { return p.video.fps; }));
    k.push_back(integer(
        "video.quality", 1, 100, [](Profile & p) -> auto& { return p.video.quality; }));
    k.push_back(boolean(
        "video.follow_hand", [](Profile & p) -> auto& { return p.video.follow_hand; }));
    k.push_back(num(
        "video.render_hz", 1, 240, [](Profile & p) -> auto& { return p.video.render_hz; }));
    k.push_back(integer(
        "video.reassembly_slots", 1, 64,
        [](Profile & p) -> auto& { return p.video.reassembly_slots; }));
    k.push_back(num(
        "video.frame_timeout_ms", 1, 60000,
        [](Profile & p) -> auto& { return p.video.frame_timeout_ms; }));

    k.push_back(num(
        "master.haptic_rate_hz", 100, 10000,
        [](Profile & p) -> auto& { return p.master.haptic_rate_hz; }));
    k.push_back(choice(
        "master.device", [](Profile & p) -> auto& { return p.master.device; }));
    k.push_back(num(
        "master.position_scale", 0.01, 100,
        [](Profile & p) -> auto& { return p.master.position_scale; }));
    k.push_back(vec3(
        "master.device_rpy_deg", -360, 360,
        [](Profile & p) -> auto& { return p.master.device_rpy_deg; }));
    k.push_back(boolean(
        "master.map_orientation", [](Profile & p) -> auto& { return p.master.map_orientation; }));
    k.push_back(num(
        "master.force_scale", 0, 100, [](Profile & p) -> auto& { return p.master.force_scale; }));
    k.push_back(num(
        "master.max_force_N", 0, 50, [](Profile & p) -> auto& { return p.master.max_force_N; }));
    k.push_back(num(
        "master.max_force_rate_N_per_s", 0, 1e6,
        [](Profile & p) -> auto& { return p.master.max_force_rate_N_per_s; }));
    k.push_back(boolean(
        "master.phase_align", [](Profile & p) -> auto& { return p.master.phase_align; }));
    k.push_back(num(
        "master.phase_margin_us", 0, 10000,
        [](Profile & p) -> auto& { return p.master.phase_margin_us; }));
    k.push_back(integer(
        "master.command_divider", 1, 1000,
        [](Profile & p) -> auto& { return p.master.command_divider; }));

    k.push_back(num(
        "slave.control_rate_hz", 100, 10000,
        [](Profile & p) -> auto& { return p.slave.control_rate_hz; }));
    k.push_back(num(
        "slave.clock_offset_ms", -1e9, 1e9,
        [](Profile & p) -> auto& { return p.slave.clock_offset_ms; }));
    k.push_back(choice(
        "slave.mode", [](Profile & p) -> auto& { return p.slave.mode; }));
    k.push_back(choice(
        "slave.threading.mode", [](Profile & p) -> auto& { return p.slave.threading.mode; }));
    k.push_back(integer(
        "slave.threading.time_slice_us", 0, 1000000,
        [](Profile & p) -> auto& { return p.slave.threading.time_slice_us; }));
    k.push_back(cpus(
        "slave.threading.cpus", [](Profile & p) -> auto& { return p.slave.threading.cpus; }));
    k.push_back(integer(
        "slave.threading.control_priority", 0, 99,
        [](Profile & p) -> auto& { return p.slave.threading.control_priority; }));
    k.push_back(integer(
        "slave.threading.receive_priority", 0, 99,
        [](Profile & p) -> auto& { return p.slave.threading.receive_priority; }));
    k.push_back(integer(
        "slave.threading.camera_priority", 0, 99,
        [](Profile & p) -> auto& { return p.slave.threading.camera_priority; }));

    k.push_back(text(
        "arm.model", {"sim", "mujoco"}, [](Profile & p) -> auto& { return p.arm.model; }));
    k.push_back(text(
        "arm.model_file", {}, [](Profile & p) -> auto& { return p.arm.model_file; }));
    k.push_back(num(
        "arm.servo_stiffness_N_per_m", 10, 1e6,
        [](Profile & p) -> auto& { return p.arm.servo_stiffness_N_per_m; }));
    k.push_back(num(
        "arm.servo_damping_ratio", 0.05, 10,
        [](Profile & p) -> auto& { return p.arm.servo_damping_ratio; }));
    k.push_back(num(
        "arm.servo_reference_mass_kg", 0.1, 500,
        [](Profile & p) -> auto& { return p.arm.servo_reference_mass_kg; }));
    k.push_back(num(
        "arm.motion_a_s_per_mm", 0, 1,
        [](Profile & p) -> auto& { return p.arm.motion_a_s_per_mm; }));
    k.push_back(num(
        "arm.motion_b_s", 0, 60, [](Profile & p) -> auto& { return p.arm.motion_b_s; }));
    k.push_back(num(
        "arm.motion_noise_s", 0, 10, [](Profile & p) -> auto& { return p.arm.motion_noise_s; }));
    k.push_back(integer(
        "arm.seed", 0, 9.007e15, [](Profile & p) -> auto& { return p.arm.seed; }));

    k.push_back(text(
        "fts.model", {"sim"}, [](Profile & p) -> auto& { return p.fts.model; }));
    k.push_back(num(
        "fts.rate_hz", 1, 10000, [](Profile & p) -> auto& { return p.fts.rate_hz; }));
    k.push_back(num(
        "fts.noise_N", 0, 100, [](Profile & p) -> auto& { return p.fts.noise_N; }));
    k.push_back(num(
        "fts.noise_Nm", 0, 100, [](Profile & p) -> auto& { return p.fts.noise_Nm; }));
    k.push_back(vec3(
        "fts.bias_N", -1000, 1000, [](Profile & p) -> auto& { return p.fts.bias_N; }));
    k.push_back(vec3(
        "fts.bias_Nm", -100, 100, [](Profile & p) -> auto& { return p.fts.bias_Nm; }));
    k.push_back(integer(
        "fts.tare_samples", 0, 100000, [](Profile & p) -> auto& { return p.fts.tare_samples; }));
    k.push_back(integer(
        "fts.seed", 0, 9.007e15, [](Profile & p) -> auto& { return p.fts.seed; }));

    k.push_back(num(
        "world.surface_stiffness_N_per_m", 0, 1e7,
        [](Profile & p) -> auto& { return p.world.surface_stiffness_N_per_m; }));
    k.push_back(num(
        "world.surface_damping_Ns_per_m", 0, 1e5,
        [](Profile & p) -> auto& { return p.world.surface_damping_Ns_per_m; }));
    k.push_back(num(
        "world.friction", 0, 10, [](Profile & p) -> auto& { return p.world.friction; }));
    k.push_back(num(
        "world.tip_radius_m", 0.0005, 0.2,
        [](Profile & p) -> auto& { return p.world.tip_radius_m; }));
    k.push_back(num(
        "world.block_height_m", 0, 0.2,
        [](Profile & p) -> auto& { return p.world.block_height_m; }));
    k.push_back(num(
        "world.block_appears_s", 0, 1e6,
        [](Profile & p) -> auto& { return p.world.block_appears_s; }));

    k.push_back(choice(
        "control.architecture", [](Profile & p) -> auto& { return p.control.architecture; }));
    k.push_back(num(
        "control.model_prior_stiffness_N_per_m", 1, 1e6,
        [](Profile & p) -> auto& { return p.control.model_prior_stiffness_N_per_m; }));
    k.push_back(num(
        "control.model_min_stiffness_N_per_m", 0, 1e6,
        [](Profile & p) -> auto& { return p.control.model_min_stiffness_N_per_m; }));
    k.push_back(num(
        "control.model_max_stiffness_N_per_m", 1, 1e6,
        [](Profile & p) -> auto& { return p.control.model_max_stiffness_N_per_m; }));
    k.push_back(num(
        "control.model_blend_s", 0.001, 10,
        [](Profile & p) -> auto& { return p.control.model_blend_s; }));
    k.push_back(num(
        "control.model_force_rate_N_per_s", 0.01, 1e5,
        [](Profile & p) -> auto& { return p.control.model_force_rate_N_per_s; }));

    k.push_back(integer(
        "operator.seed", 0, 9.007e15, [](Profile & p) -> auto& { return p.op.seed; }));
    k.push_back(num(
        "operator.press_depth_m", 0, 0.05,
        [](Profile & p) -> auto& { return p.op.press_depth_m; }));
    k.push_back(num(
        "operator.time_scale", 0.1, 100, [](Profile & p) -> auto& { return p.op.time_scale; }));
    k.push_back(num(
        "operator.tremor_m", 0, 0.01, [](Profile & p) -> auto& { return p.op.tremor_m; }));
    k.push_back(boolean(
        "operator.repeat", [](Profile & p) -> auto& { return p.op.repeat; }));
    k.push_back(boolean(
        "operator.wait_for_arm", [](Profile & p) -> auto& { return p.op.wait_for_arm; }));
    k.push_back(num(
        "operator.arrive_tolerance_mm", 0.1, 100,
        [](Profile & p) -> auto& { return p.op.arrive_tolerance_mm; }));
    k.push_back(choice(
        "operator.task", [](Profile & p) -> auto& { return p.op.task; }));
    k.push_back(choice(
        "operator.grip", [](Profile & p) -> auto& { return p.op.grip; }));
    k.push_back(num(
        "operator.hand.mass_kg", 0, 10, [](Profile & p) -> auto& { return p.op.hand_mass_kg; }));
    k.push_back(num(
        "operator.hand.damping_Ns_per_m", 0, 1000,
        [](Profile & p) -> auto& { return p.op.hand_damping_Ns_per_m; }));
    k.push_back(num(
        "operator.hand.stiffness_N_per_m", 0, 1e5,
        [](Profile & p) -> auto& { return p.op.hand_stiffness_N_per_m; }));
    k.push_back(num(
        "operator.push_force_N", 0, 10, [](Profile & p) -> auto& { return p.op.push_force_N; }));
    k.push_back(num(
        "operator.push_swing", 0, 1, [](Profile & p) -> auto& { return p.op.push_swing; }));
    k.push_back(num(
        "operator.push_hz", 0.01, 20, [](Profile & p) -> auto& { return p.op.push_hz; }));
    k.push_back(num(
        "operator.stylus.mass_kg", 0.001, 10,
        [](Profile & p) -> auto& { return p.op.stylus_mass_kg; }));
    k.push_back(num(
        "operator.stylus.friction_N", 0, 10,
        [](Profile & p) -> auto& { return p.op.stylus_friction_N; }));

    k.push_back(choice(
        "sync.mode", [](Profile & p) -> auto& { return p.sync.mode; }));
    k.push_back(num(
        "sync.model_a_s_per_mm", 1e-6, 1,
        [](Profile & p) -> auto& { return p.sync.model_a_s_per_mm; }));
    k.push_back(num(
        "sync.model_b_s", 0, 10, [](Profile & p) -> auto& { return p.sync.model_b_s; }));
    k.push_back(text(
        "sync.model_file", {}, [](Profile & p) -> auto& { return p.sync.model_file; }));
    k.push_back(boolean(
        "sync.online", [](Profile & p) -> auto& { return p.sync.online; }));
    k.push_back(num(
        "sync.forgetting", 0.8, 1, [](Profile & p) -> auto& { return p.sync.forgetting; }));
    k.push_back(num(
        "sync.deadband_mm", 0, 50, [](Profile & p) -> auto& { return p.sync.deadband_mm; }));
    k.push_back(integer(
        "sync.vr_motion_frames", 1, 10000,
        [](Profile & p) -> auto& { return p.sync.vr_motion_frames; }));
    k.push_back(num(
        "sync.arm_state_hz", 1, 1000, [](Profile & p) -> auto& { return p.sync.arm_state_hz; }));
    k.push_back(num(
        "sync.blocking_timeout_ms", 10, 600000,
        [](Profile & p) -> auto& { return p.sync.blocking_timeout_ms; }));
    k.push_back(num(
        "sync.misop_mm", 0.1, 1000, [](Profile & p) -> auto& { return p.sync.misop_mm; }));
    k.push_back(num(
        "sync.observer_gain", 0, 1, [](Profile & p) -> auto& { return p.sync.observer_gain; }));

    k.push_back(text(
        "log.level", {"trace", "debug", "info", "warn", "error", "off"},
        [](Profile & p) -> auto& { return p.log.level; }));

    k.push_back(text(
        "security.key_dir", {}, [](Profile & p) -> auto& { return p.security.key_dir; }));
    k.push_back(boolean(
        "security.insecure", [](Profile & p) -> auto& { return p.security.insecure; }));

    k.push_back(strings(
        "sweep.grid", [](Profile & p) -> auto& { return p.sweep.grid; }));
    k.push_back(num(
        "sweep.duration_s", 0.5, 86400, [](Profile & p) -> auto& { return p.sweep.duration_s; }));
    k.push_back(integer(
        "sweep.repeats", 1, 1000, [](Profile & p) -> auto& { return p.sweep.repeats; }));
    return k;
  }();
  return s;
}

const KeyDef* findKey(const std::string& key) {
  for (const auto& k : schema()) {
    if (k.key == key) return &k;
  }
  return nullptr;
}

// Keys that have moved: a profile still using the old name is told the new one.
constexpr std::pair<const char*, const char*> kMovedKeys[] = {
    {"net.link_timeout_ms", "safety.link_timeout_ms"},
    {"fts.stiffness_N_per_m", "world.surface_stiffness_N_per_m"},
    {"fts.damping_Ns_per_m", "world.surface_damping_Ns_per_m"},
    {"fts.friction", "world.friction"},
    {"fts.tip_radius_m", "world.tip_radius_m"},
};

// The error for a key the schema does not have, naming the new key of a moved one.
ConfigError unknownKeyError(const std::string& where, const std::string& key) {
  for (const auto& [old_key, new_key] : kMovedKeys) {
    if (key == old_key) {
      return ConfigError(where + ": key '" + key + "' has moved: use '" + new_key + "'");
    }
  }
  return ConfigError(where + ": unknown key '" + key + "'");
}

// Converts a TOML node to the key's kind, checking the type and range.
Value convert(const KeyDef& def, const toml::node& node, const std::string& where) {
  auto fail = [&](const std::string& why) {
    return ConfigError(where + ": key '" + def.key + "' " + why);
  };
  auto show = [&](double v) {
    return def.kind == Kind::kInt ? std::to_string(static_cast<int64_t>(v)) : showDouble(v);
  };
  auto checkRange = [&](double v) {
    if (!std::isfinite(v) || v < def.min || v > def.max) {
      throw fail("= " + show(v) + " is out of range [" + show(def.min) + ", " + show(def.max) +
                 "]");
    }
  };
  switch (def.kind) {
    case Kind::kDouble: {
      double v = 0;
      if (auto d = node.value_exact<double>())
        v = *d;
      else if (auto i = node.value_exact<int64_t>())
        v = static_cast<double>(*i);
      else
        throw fail("must be " + std::string(kindName(def.kind)));
      checkRange(v);
      return v;
    }
    case Kind::kInt: {
      auto i = node.value_exact<int64_t>();
      if (!i) throw fail("must be " + std::string(kindName(def.kind)));
      checkRange(static_cast<double>(*i));
      return *i;
    }
    case Kind::kBool: {
      auto b = node.value_exact<bool>();
      if (!b) throw fail("must be " + std::string(kindName(def.kind)));
      return *b;
    }
    case Kind::kString:
    case Kind::kCpuList: {
      auto s = node.value_exact<std::string>();
      if (!s) throw fail("must be " + std::string(kindName(def.kind)));
      if (!def.choices.empty() &&
          std::find(def.choices.begin(), def.choices.end(), *s) == def.choices.end()) {
        std::string list;
        for (const auto& c : def.choices) list += (list.empty() ? "" : ", ") + detail::tomlQuote(c);
        throw fail("= " + detail::tomlQuote(*s) + " is not one of " + list);
      }
      return *s;
    }
    case Kind::kVec3: {
      const auto* arr = node.as_array();
      if (!arr || arr->size() != 3) throw fail("must be " + std::string(kindName(def.kind)));
      std::array<double, 3> a{};
      for (size_t i = 0; i < 3; ++i) {
        const auto& e = *arr->get(i);
        if (auto d = e.value_exact<double>())
          a[i] = *d;
        else if (auto n = e.value_exact<int64_t>())
          a[i] = static_cast<double>(*n);
        else
          throw fail("must be " + std::string(kindName(def.kind)));
        checkRange(a[i]);
      }
      return a;
    }
    case Kind::kStringList: {
      const auto* arr = node.as_array();
      if (!arr) throw fail("must be " + std::string(kindName(def.kind)));
      std::vector<std::string> v;
      for (const auto& e : *arr) {
        auto str = e.value_exact<std::string>();
        if (!str) throw fail("must be " + std::string(kindName(def.kind)));
        v.push_back(*str);
      }
      return v;
    }
  }
  throw fail("has an unsupported type");
}

// Flattens nested tables into dotted keys, in document order.
void flatten(const toml::table& t, const std::string& prefix,
             std::vector<std::pair<std::string, const toml::node*>>& out) {
  for (const auto& [k, v] : t) {
    const std::string key = prefix + std::string(k.str());
    if (const auto* sub = v.as_table()) {
      flatten(*sub, key + ".", out);
    } else {
      out.emplace_back(key, &v);
    }
  }
}

// Cross-key checks that a single key's range cannot express.
void validate(const Profile& p, const std::string& where) {
  const double ratio = p.slave.control_rate_hz / p.fts.rate_hz;
  if (p.fts.rate_hz > p.slave.control_rate_hz || std::abs(ratio - std::round(ratio)) > 1e-9) {
    throw ConfigError(
        where + ": key 'fts.rate_hz' = " + showDouble(p.fts.rate_hz) +
        " must divide slave.control_rate_hz = " + showDouble(p.slave.control_rate_hz));
  }
  for (const auto& [dir, d] :
       {std::pair{"to_slave", &p.link.to_slave}, std::pair{"to_master", &p.link.to_master}}) {
    // Bursts are bursts only from the mean run independent loss has, 1 / (1 - loss): shorter
    // ones would spread the losses more evenly than chance. (From there on the chain reaches
    // any average loss: it needs L >= loss / (1 - loss).)
    if (d->loss_burst > 1.0 && d->loss > 0.0 && d->loss < 1.0 &&
        d->loss_burst < 1.0 / (1.0 - d->loss)) {
      throw ConfigError(where + ": key 'link." + dir +
                        ".loss_burst' = " + showDouble(d->loss_burst) +
                        " is shorter than independent loss's mean run " + "at link." + dir +
                        ".loss = " + showDouble(d->loss) + " (1 / (1 - loss) = " +
                        showDouble(1.0 / (1.0 - d->loss)) + "); 1 selects independent loss");
    }
  }
  if (p.link.enabled && p.link.host == p.net.slave_host &&
      p.link.master_port == p.net.slave_control_port) {
    throw ConfigError(where +
                      ": key 'link.master_port' equals net.slave_control_port on the same host");
  }
  if (p.net.slave_video_port != 0 && p.net.slave_video_port == p.net.slave_control_port) {
    throw ConfigError(where + ": key 'net.slave_video_port' equals net.slave_control_port");
  }
  if (p.link.master_video_port == p.link.master_port) {
    throw ConfigError(where + ": key 'link.master_video_port' equals link.master_port");
  }
  if (p.link.enabled && p.link.host == p.net.slave_host &&
      (p.link.master_video_port == p.net.slave_video_port ||
       p.link.master_video_port == p.net.slave_control_port ||
       p.link.master_port == p.net.slave_video_port)) {
    throw ConfigError(where + ": the link's master-side ports collide with the slave's ports");
  }
  if (p.sync.arm_state_hz > p.slave.control_rate_hz) {
    throw ConfigError(
        where + ": key 'sync.arm_state_hz' = " + showDouble(p.sync.arm_state_hz) +
        " must not exceed slave.control_rate_hz = " + showDouble(p.slave.control_rate_hz));
  }
  for (size_t i = 0; i < 3; ++i) {
    if (!(p.safety.workspace_min_m[i] < p.safety.workspace_max_m[i])) {
      throw ConfigError(where +
                        ": key 'safety.workspace_min_m' must be below "
                        "safety.workspace_max_m on every axis (" +
                        std::string(1, "xyz"[i]) + ": " + showDouble(p.safety.workspace_min_m[i]) +
                        " is not below " + showDouble(p.safety.workspace_max_m[i]) + ")");
    }
  }
  // Heartbeats keep the watchdog quiet while no command flows (not anchored, e-stop).
  if (!(p.net.heartbeat_ms < p.safety.link_timeout_ms)) {
    throw ConfigError(
        where + ": key 'net.heartbeat_ms' = " + showDouble(p.net.heartbeat_ms) +
        " must be below safety.link_timeout_ms = " + showDouble(p.safety.link_timeout_ms));
  }
  if (!(p.safety.ft_stale_ms * p.fts.rate_hz > 1000.0)) {
    throw ConfigError(
        where + ": key 'safety.ft_stale_ms' = " + showDouble(p.safety.ft_stale_ms) +
        " must exceed the FT sample period (fts.rate_hz = " + showDouble(p.fts.rate_hz) + ")");
  }
  if (p.video.width % 2 != 0 || p.video.height % 2 != 0) {
    throw ConfigError(where + ": keys 'video.width' and 'video.height' must be even (" +
                      std::to_string(p.video.width) + "x" + std::to_string(p.video.height) + ")");
  }
  // Streamed setpoints need an arm whose controller tracks them in physics.
  if (p.slave.mode == SlaveMode::kServo && p.arm.model != "mujoco") {
    throw ConfigError(where +
                      ": key 'slave.mode' = \"servo\" needs arm.model = \"mujoco\" (arm.model = " +
                      detail::tomlQuote(p.arm.model) + ")");
  }
  // Passivity control holds the servo's setpoint back; a planner's motions have no such setpoint.
  // The local model's slave tracks the hand's commands in servo mode too.
  if (p.control.architecture != ControlArchitecture::kDirect && p.slave.mode != SlaveMode::kServo) {
    throw ConfigError(where + ": key 'control.architecture' = " +
                      detail::tomlQuote(enumName(p.control.architecture)) +
                      " needs slave.mode = \"servo\"");
  }
  if (p.control.model_min_stiffness_N_per_m >= p.control.model_max_stiffness_N_per_m) {
    throw ConfigError(where +
                      ": key 'control.model_min_stiffness_N_per_m' must be below "
                      "control.model_max_stiffness_N_per_m");
  }
  if (p.control.model_prior_stiffness_N_per_m < p.control.model_min_stiffness_N_per_m ||
      p.control.model_prior_stiffness_N_per_m > p.control.model_max_stiffness_N_per_m) {
    throw ConfigError(where +
                      ": key 'control.model_prior_stiffness_N_per_m' must lie within "
                      "control.model_min_stiffness_N_per_m and model_max_stiffness_N_per_m");
  }
  // Blocking waits for each motion's report; a servo streams setpoints and reports no motions.
  if (p.slave.mode == SlaveMode::kServo && p.sync.mode == SyncMode::kBlocking) {
    throw ConfigError(where +
                      ": key 'sync.mode' = \"blocking\" needs slave.mode = \"planner\" (a servo "
                      "streams setpoints and reports no motions to wait for)");
  }
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read profile file '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

std::vector<std::string> builtinProfileNames() {
  std::vector<std::string> names;
  for (const auto& [n, _] : embeddedProfiles()) names.push_back(n);
  return names;
}

std::optional<std::string> builtinProfileText(const std::string& name) {
  for (const auto& [n, text] : embeddedProfiles()) {
    if (n == name) return text;
  }
  return std::nullopt;
}

namespace {

// A message with its control characters and invalid UTF-8 escaped ("\n", "\xff"), so that it
// prints as one line of text.
std::string oneLine(const std::string& s) {
  std::string out;
  for (size_t i = 0, len = 1; i < s.size(); i += len) {
    const char32_t c = detail::decodeUtf8(s, i, len);
    if (c == '\n') {
      out += "\\n";
    } else if (c < 0x20 || c == 0x7f || (c == 0xFFFD && len == 1)) {
      char esc[8];
      std::snprintf(esc, sizeof esc, "\\x%02x", static_cast<unsigned char>(s[i]));
      out += esc;
    } else {
      out.append(s, i, len);
    }
  }
  return out;
}

Profile parseProfileText(const std::string& toml_text, const std::string& source,
                         const std::vector<std::string>& overrides) {
  if (const auto why = detail::tomlTextProblem(toml_text)) throw ConfigError(source + ":" + *why);
  toml::table table;
  try {
    table = toml::parse(toml_text, source);
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw ConfigError(source + ":" + std::to_string(b.line) + ":" + std::to_string(b.column) +
                      ": " + std::string(e.description()));
  }
  Profile p;
  std::vector<std::pair<std::string, const toml::node*>> keys;
  flatten(table, "", keys);
  // [link] keys set both directions; apply them before the per-direction overrides.
  std::stable_sort(keys.begin(), keys.end(), [](const auto& a, const auto& b) {
    return std::count(a.first.begin(), a.first.end(), '.') <
           std::count(b.first.begin(), b.first.end(), '.');
  });
  for (const auto& [key, node] : keys) {
    const KeyDef* def = findKey(key);
    if (!def) throw unknownKeyError(source, key);
    def->set(p, convert(*def, *node, source));
  }
  // Command-line overrides, in order.
  for (const auto& o : overrides) {
    const std::string where = "--set " + o;
    const auto eq = o.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw ConfigError(where + ": expected section.key=value");
    }
    const std::string key = o.substr(0, eq);
    const std::string value = o.substr(eq + 1);
    if (!detail::validUtf8(o)) throw ConfigError(where + ": not valid UTF-8");
    const KeyDef* def = findKey(key);
    if (!def) throw unknownKeyError(where, key);
    // String keys take the value as written (--set log.level=debug, realtime.haptic_cpus=1),
    // unless it is a quoted TOML string; other keys parse it as a TOML value.
    toml::table t;
    const bool text_key = def->kind == Kind::kString || def->kind == Kind::kCpuList;
    if (const auto why = detail::tomlTextProblem(value, true)) {
      throw ConfigError(where + ": " + *why);
    }
    try {
      t = toml::parse("v = " + value);
      if (text_key && !t.get("v")->is_string()) t = toml::table{{"v", value}};
    } catch (const toml::parse_error&) {
      t = toml::table{{"v", value}};
    }
    def->set(p, convert(*def, *t.get("v"), where + " (over " + source + ")"));
  }
  // A calibrated motion model (tele-calibrate's motion_model.toml) replaces the model keys.
  if (!p.sync.model_file.empty()) {
    const MotionModelFile f = readMotionModelFile(p.sync.model_file);
    p.sync.model_a_s_per_mm = f.fit.model.a_s_per_mm;
    p.sync.model_b_s = f.fit.model.b_s;
  }
  validate(p, source);
  p.profile.source = source;
  return p;
}

}  // namespace

Profile parseProfile(const std::string& toml_text, const std::string& source,
                     const std::vector<std::string>& overrides) {
  // Every refusal is one line, whatever the text, key or override it quotes holds.
  try {
    return parseProfileText(toml_text, source, overrides);
  } catch (const ConfigError& e) {
    throw ConfigError(oneLine(e.what()));
  }
}

Profile loadProfile(const std::string& name_or_path, const std::vector<std::string>& overrides) {
  const bool is_path =
      name_or_path.find('/') != std::string::npos ||
      (name_or_path.size() > 5 && name_or_path.compare(name_or_path.size() - 5, 5, ".toml") == 0);
  if (is_path) return parseProfile(readFile(name_or_path), name_or_path, overrides);
  if (auto text = builtinProfileText(name_or_path)) {
    return parseProfile(*text, "embedded:" + name_or_path, overrides);
  }
  std::string names;
  for (const auto& n : builtinProfileNames()) names += (names.empty() ? "" : ", ") + n;
  throw ConfigError("unknown profile '" + name_or_path + "' (built in: " + names +
                    "; or give a path to a .toml file)");
}

std::vector<int> effectiveCpus(const Profile& p, const std::string& side) {
  if (side == "master") return p.threading.cpus;
  const std::vector<int>& own = side == "slave" ? p.slave.threading.cpus : p.link.cpus;
  if (!own.empty() || p.threading.cpus.empty()) return own;
  // Keep off the master's CPUs so that its figures are its own.
  std::vector<int> rest;
  for (const int c : onlineCpus()) {
    if (std::find(p.threading.cpus.begin(), p.threading.cpus.end(), c) == p.threading.cpus.end()) {
      rest.push_back(c);
    }
  }
  return rest;
}

Quat deviceInBase(const Profile& p) {
  constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
  const auto& rpy = p.master.device_rpy_deg;
  return Quat(Eigen::AngleAxisd(rpy[2] * kDegToRad, Vec3::UnitZ()) *
              Eigen::AngleAxisd(rpy[1] * kDegToRad, Vec3::UnitY()) *
              Eigen::AngleAxisd(rpy[0] * kDegToRad, Vec3::UnitX()));
}

nlohmann::json profileJson(const Profile& p) {
  const std::string text = dumpProfile(p);
  const toml::table table = toml::parse(text, std::string_view{"resolved profile"});
  std::ostringstream json;
  json << toml::json_formatter{table};
  return nlohmann::json::parse(json.str());
}

std::string dumpProfile(const Profile& p) {
  std::map<std::string, std::vector<std::string>> sections;
  for (const auto& k : schema()) {
    const auto dot = k.key.rfind('.');
    sections[k.key.substr(0, dot)].push_back(k.key.substr(dot + 1) + " = " + k.show(p));
  }
  std::string out;
  for (const auto& [section, lines] : sections) {
    out += "[" + section + "]\n";
    for (const auto& l : lines) out += l + "\n";
    out += "\n";
  }
  return out;
}

}  // namespace tele
