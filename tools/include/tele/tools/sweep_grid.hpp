// The grid of a latency sweep (tele-sweep): axes such as "video.fps=1,2,5", one per profile key
// that varies, their cross product as points, and the `--set` overrides each point adds to the
// profile. Any profile key may be an axis; the special axis "resolution=1280x720,1920x1080" sets
// video.width and video.height together. Axes come from the profile's [sweep] grid and from the
// command line, where an axis replaces the profile's axis of the same key.
//
//   auto axes = tele::sweep::mergeAxes(tele::sweep::parseAxes(p.sweep.grid, "sweep.grid"),
//                                      tele::sweep::parseAxes({"video.fps=2,5"}, "--grid"));
//   for (const auto& pt : tele::sweep::expandGrid(axes))
//     tele::loadProfile("default", pt.overrides({"link.jitter_ms=0"}));
//
// Not real-time: set-up code of a tool. Errors are tele::ConfigError.
#pragma once

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

namespace tele::sweep {

// The axis that sets video.width and video.height from "WxH" values.
inline constexpr const char* kResolutionAxis = "resolution";

// One axis: a profile key (or "resolution") and its values, as written, in the order given.
struct Axis {
  std::string key;
  std::vector<std::string> values;
};

// Parses "key=v1,v2,...". `where` names the source in errors ("--grid", "sweep.grid"). Throws
// tele::ConfigError on a missing '=', an empty key, an empty list or value, a repeated value,
// or a resolution that is not WxH with positive integers.
Axis parseAxis(const std::string& text, const std::string& where);

// Parses each of `texts`; also throws tele::ConfigError when two of them name the same key.
std::vector<Axis> parseAxes(const std::vector<std::string>& texts, const std::string& where);

// `base` with each axis of `overrides` replacing the one of the same key in place, or appended.
// Throws tele::ConfigError when "resolution" and video.width or video.height are both axes.
std::vector<Axis> mergeAxes(std::vector<Axis> base, const std::vector<Axis>& overrides);

// The "key=value" profile overrides of one axis value: resolution=WxH gives video.width=W and
// video.height=H, any other axis gives itself.
std::vector<std::string> axisOverrides(const std::string& key, const std::string& value);

// One point of the grid: a value on every axis.
struct Point {
  size_t index = 0;                                         // 0-based, in expansion order
  std::vector<std::pair<std::string, std::string>> coords;  // (axis key, value), axis order

  // `base` followed by this point's axis overrides (so that the axes win).
  [[nodiscard]] std::vector<std::string> overrides(const std::vector<std::string>& base) const;
  // "threading.mode=single, video.fps=2"; "(the profile as is)" without axes.
  [[nodiscard]] std::string describe() const;
  // A directory-safe name: "p003-single-2".
  [[nodiscard]] std::string name() const;
  // The value on axis `key`, or nullptr when `key` is not an axis.
  [[nodiscard]] const std::string* value(const std::string& key) const;
};

// The cross product of `axes`, the first axis varying slowest and the last fastest; without
// axes, one point (the profile as is). Throws tele::ConfigError beyond kMaxPoints points.
std::vector<Point> expandGrid(const std::vector<Axis>& axes);

inline constexpr size_t kMaxPoints = 10000;

}  // namespace tele::sweep
