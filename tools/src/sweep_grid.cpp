#include "tele/tools/sweep_grid.hpp"

#include <algorithm>
#include <cctype>

#include "tele/core/error.hpp"

namespace tele::sweep {

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

bool isDigits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return std::isdigit(c); });
}

// Splits "WxH" into its two integers as text; false unless both are positive integers.
bool splitResolution(const std::string& v, std::string& w, std::string& h) {
  const auto x = v.find_first_of("xX");
  if (x == std::string::npos) return false;
  w = v.substr(0, x);
  h = v.substr(x + 1);
  return isDigits(w) && isDigits(h) && w.size() <= 6 && h.size() <= 6 && std::stoi(w) > 0 &&
         std::stoi(h) > 0;
}

}  // namespace

Axis parseAxis(const std::string& text, const std::string& where) {
  const std::string in = where + " '" + text + "'";
  const auto eq = text.find('=');
  if (eq == std::string::npos) throw ConfigError(in + ": expected key=v1,v2,...");
  Axis a{trim(text.substr(0, eq)), {}};
  if (a.key.empty()) throw ConfigError(in + ": the axis has no key");
  const std::string list = text.substr(eq + 1);
  if (trim(list).empty()) throw ConfigError(in + ": axis '" + a.key + "' has no values");
  // Split on commas; every value must be there once and only once.
  size_t from = 0;
  while (true) {
    const auto comma = list.find(',', from);
    const std::string v = trim(list.substr(from, comma - from));
    if (v.empty()) throw ConfigError(in + ": axis '" + a.key + "' has an empty value");
    if (std::find(a.values.begin(), a.values.end(), v) != a.values.end()) {
      throw ConfigError(in + ": axis '" + a.key + "' repeats the value '" + v + "'");
    }
    a.values.push_back(v);
    if (comma == std::string::npos) break;
    from = comma + 1;
  }
  // The resolution axis is ours to parse; the profile loader checks every other key.
  if (a.key == kResolutionAxis) {
    for (const auto& v : a.values) {
      std::string w, h;
      if (!splitResolution(v, w, h)) {
        throw ConfigError(in + ": resolution '" + v + "' is not WIDTHxHEIGHT, e.g. 1280x720");
      }
    }
  }
  return a;
}

std::vector<Axis> parseAxes(const std::vector<std::string>& texts, const std::string& where) {
  std::vector<Axis> axes;
  for (const auto& t : texts) {
    Axis a = parseAxis(t, where);
    for (const auto& b : axes) {
      if (b.key == a.key) throw ConfigError(where + ": axis '" + a.key + "' is given twice");
    }
    axes.push_back(std::move(a));
  }
  return axes;
}

std::vector<Axis> mergeAxes(std::vector<Axis> base, const std::vector<Axis>& overrides) {
  for (const auto& o : overrides) {
    auto it = std::find_if(base.begin(), base.end(), [&](const Axis& a) { return a.key == o.key; });
    if (it != base.end())
      *it = o;
    else
      base.push_back(o);
  }
  // Two axes that set the same key would silently fight over it.
  auto has = [&](const char* key) {
    return std::any_of(base.begin(), base.end(), [&](const Axis& a) { return a.key == key; });
  };
  if (has(kResolutionAxis) && (has("video.width") || has("video.height"))) {
    throw ConfigError(
        "the grid has both a 'resolution' axis and a video.width or video.height "
        "axis; keep one");
  }
  return base;
}

std::vector<std::string> axisOverrides(const std::string& key, const std::string& value) {
  std::string w, h;
  if (key == kResolutionAxis && splitResolution(value, w, h)) {
    return {"video.width=" + w, "video.height=" + h};
  }
  return {key + "=" + value};
}

std::vector<std::string> Point::overrides(const std::vector<std::string>& base) const {
  std::vector<std::string> out = base;
  for (const auto& [key, v] : coords) {
    for (auto& o : axisOverrides(key, v)) out.push_back(std::move(o));
  }
  return out;
}

std::string Point::describe() const {
  if (coords.empty()) return "(the profile as is)";
  std::string s;
  for (const auto& [key, v] : coords) s += (s.empty() ? "" : ", ") + key + "=" + v;
  return s;
}

std::string Point::name() const {
  std::string n = std::to_string(index);
  n = "p" + std::string(n.size() < 3 ? 3 - n.size() : 0, '0') + n;
  // Values only, with anything a shell or a file system might mind replaced.
  for (const auto& [key, v] : coords) {
    std::string safe = v;
    for (char& c : safe) {
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.') c = '_';
    }
    n += "-" + safe;
  }
  return n;
}

const std::string* Point::value(const std::string& key) const {
  for (const auto& [k, v] : coords) {
    if (k == key) return &v;
  }
  return nullptr;
}

std::vector<Point> expandGrid(const std::vector<Axis>& axes) {
  size_t total = 1;
  for (const auto& a : axes) {
    total *= a.values.size();
    if (total > kMaxPoints) {
      throw ConfigError("the grid has more than " + std::to_string(kMaxPoints) + " points");
    }
  }
  // Mixed-radix counting, the last axis as the lowest digit.
  std::vector<Point> points(total);
  for (size_t i = 0; i < total; ++i) {
    points[i].index = i;
    size_t rest = i;
    points[i].coords.resize(axes.size());
    for (size_t k = axes.size(); k-- > 0;) {
      const size_t n = axes[k].values.size();
      points[i].coords[k] = {axes[k].key, axes[k].values[rest % n]};
      rest /= n;
    }
  }
  return points;
}

}  // namespace tele::sweep
