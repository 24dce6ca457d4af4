// The closed sets of tele's modes and states, typed. A profile's strings become these enums once,
// when it loads; names appear only at the edges (profile files, JSON, logs, the command line).
//
//   if (p.threading.mode == tele::ThreadingMode::kSingle) ...
//   j["mode"] = tele::enumName(p.sync.mode);                       // "predictive"
//   std::optional<tele::SyncMode> m = tele::parseEnum<tele::SyncMode>("blocking");
//
// Each enum's values run from 0 in the order of its names in EnumNames<E>::kNames. Real-time safe
// but for enumChoices().
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace tele {

// How a side processes what it receives (the paper's policy switch): threading.mode and
// slave.threading.mode.
enum class ThreadingMode : uint8_t { kSingle, kMulti };

// How the VR arm follows the real one and which operator targets become commands (sync.mode,
// docs/sync.md).
enum class SyncMode : uint8_t { kOff, kBlocking, kPredictive };

// The master's haptic device (master.device): the scripted operator, or the mouse-and-keyboard
// pointer stylus in the window.
enum class MasterDevice : uint8_t { kScripted, kPointer };

// How firmly the simulated operator holds the stylus (operator.grip): the hand's impedance.
enum class Grip : uint8_t { kLight, kFirm };

// The simulated operator's task (operator.task): the paper's pick and place, or the bilateral
// experiment's press (free motion, approach, press with an intended force, release).
enum class OperatorTask : uint8_t { kPickAndPlace, kPress };

// How the slave arm takes commands (slave.mode): point-to-point motions planned to each target
// (the paper's), or every command a setpoint tracked continuously (streamed servoing).
enum class SlaveMode : uint8_t { kPlanner, kServo };

// The bilateral control architecture (control.architecture): direct position forward, measured
// force back; the same with time-domain passivity control on both ports (docs/passivity.md); force
// rendered on the master from a local model of the surface the slave estimates
// (docs/local-model.md).
enum class ControlArchitecture : uint8_t { kDirect, kTdpa, kLocalModel };

// A side's view of its link: nothing heard yet, heard within safety.link_timeout_ms, or not.
enum class LinkState : uint8_t { kConnecting, kUp, kDown };

template <class E>
struct EnumNames;
template <>
struct EnumNames<ThreadingMode> {
  static constexpr std::array kNames{"single", "multi"};
};
template <>
struct EnumNames<SyncMode> {
  static constexpr std::array kNames{"off", "blocking", "predictive"};
};
template <>
struct EnumNames<MasterDevice> {
  static constexpr std::array kNames{"scripted", "pointer"};
};
template <>
struct EnumNames<Grip> {
  static constexpr std::array kNames{"light", "firm"};
};
template <>
struct EnumNames<OperatorTask> {
  static constexpr std::array kNames{"pick_and_place", "press"};
};
template <>
struct EnumNames<SlaveMode> {
  static constexpr std::array kNames{"planner", "servo"};
};
template <>
struct EnumNames<ControlArchitecture> {
  static constexpr std::array kNames{"direct", "tdpa", "local_model"};
};
template <>
struct EnumNames<LinkState> {
  static constexpr std::array kNames{"connecting", "up", "down"};
};

// The stable name of a value, as profiles and metrics spell it ("?" for a value out of range).
template <class E>
constexpr const char* enumName(E e) noexcept {
  const auto i = static_cast<size_t>(e);
  return i < EnumNames<E>::kNames.size() ? EnumNames<E>::kNames[i] : "?";
}

// The value named `s`, or nothing.
template <class E>
constexpr std::optional<E> parseEnum(std::string_view s) noexcept {
  for (size_t i = 0; i < EnumNames<E>::kNames.size(); ++i) {
    if (s == EnumNames<E>::kNames[i]) return static_cast<E>(i);
  }
  return std::nullopt;
}

// Every name, in order (for error messages and the profile's schema).
template <class E>
std::vector<std::string> enumChoices() {
  return {EnumNames<E>::kNames.begin(), EnumNames<E>::kNames.end()};
}

}  // namespace tele
