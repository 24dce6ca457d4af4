#include "tele/config/motion_model_file.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>

#define TOML_EXCEPTIONS 1
#include <toml++/toml.h>

#include "tele/core/error.hpp"
#include "toml_text_check.hpp"

namespace tele {
namespace {

constexpr const char* kTable = "motion_model";

// The shortest text that reads back as the same double, always a TOML float (never an integer).
std::string tomlFloat(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, r.ptr);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

// Typed access to the [motion_model] keys, each error naming the file and the key.
class Reader {
 public:
  Reader(const toml::table& t, std::string path) : t_(t), path_(std::move(path)) {}

  [[nodiscard]] ConfigError fail(const std::string& key, const std::string& why) const {
    return ConfigError(path_ + ": key '" + std::string(kTable) + "." + key + "' " + why);
  }

  const toml::node& node(const std::string& key) const {
    const toml::node* n = t_.get(key);
    if (!n) throw fail(key, "is missing");
    return *n;
  }

  // A finite number (integers accepted) that `ok` holds for; `range` says which in the error.
  template <typename Ok>
  double number(const std::string& key, Ok ok, const std::string& range) const {
    const toml::node& n = node(key);
    double v = 0;
    if (auto d = n.value_exact<double>())
      v = *d;
    else if (auto i = n.value_exact<int64_t>())
      v = static_cast<double>(*i);
    else
      throw fail(key, "must be a number");
    if (!std::isfinite(v) || !ok(v)) {
      std::ostringstream os;
      os.precision(12);
      os << v;
      throw fail(key, "= " + os.str() + " is out of range: " + range);
    }
    return v;
  }

  int64_t integer(const std::string& key, int64_t min) const {
    const auto i = node(key).value_exact<int64_t>();
    if (!i) throw fail(key, "must be an integer");
    if (*i < min) {
      throw fail(key,
                 "= " + std::to_string(*i) + " is out of range: must be >= " + std::to_string(min));
    }
    return *i;
  }

  std::string text(const std::string& key) const {
    const auto s = node(key).value_exact<std::string>();
    if (!s) throw fail(key, "must be a string");
    return *s;
  }

 private:
  const toml::table& t_;
  std::string path_;
};

}  // namespace

std::string motionModelToml(const MotionModelFile& m) {
  const LinearFit& f = m.fit;
  std::string s;
  s += "# The arm's motion-time model Fro(L) = a * L + b (L: hand distance in mm, time in s),\n";
  s += "# fitted by least squares to measured motions (tele-calibrate; the paper's section 3.4).\n";
  s += "# A profile uses it with\n";
  s += "#   [sync]\n";
  s += "#   model_file = \"PATH/motion_model.toml\"\n";
  s += "# The standard errors are the textbook ones of ordinary least squares.\n";
  s += "\n[motion_model]\n";
  s += "a_s_per_mm = " + tomlFloat(f.model.a_s_per_mm) + "\n";
  s += "b_s = " + tomlFloat(f.model.b_s) + "\n";
  s += "a_se_s_per_mm = " + tomlFloat(f.a_se) + "    # standard error of a\n";
  s += "b_se_s = " + tomlFloat(f.b_se) + "    # standard error of b\n";
  s += "r2 = " + tomlFloat(f.r2) + "    # coefficient of determination\n";
  s += "residual_s = " + tomlFloat(f.residual_s) + "    # residual standard deviation\n";
  s += "samples = " + std::to_string(f.n) + "    # motions fitted\n";
  s += "L_min_mm = " + tomlFloat(m.L_min_mm) + "    # range of the distances fitted\n";
  s += "L_max_mm = " + tomlFloat(m.L_max_mm) + "\n";
  s += "arm = " + detail::tomlQuote(m.arm) + "    # arm.model measured\n";
  s += "profile = " + detail::tomlQuote(m.profile) + "    # profile the calibration ran with\n";
  return s;
}

MotionModelFile readMotionModelFile(const std::string& path) {
  // Read and parse the file; a parse error names its line and column.
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read motion model file '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  if (const auto why = detail::tomlTextProblem(text)) throw ConfigError(path + ":" + *why);
  toml::table root;
  try {
    root = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw ConfigError(path + ":" + std::to_string(b.line) + ":" + std::to_string(b.column) + ": " +
                      std::string(e.description()));
  }

  // Exactly one [motion_model] table with exactly the known keys.
  for (const auto& [k, v] : root) {
    if (k.str() != kTable) throw ConfigError(path + ": unknown key '" + std::string(k.str()) + "'");
  }
  const toml::table* t = root[kTable].as_table();
  if (!t) throw ConfigError(path + ": no [" + std::string(kTable) + "] table");
  static const std::set<std::string> kKeys = {
      "a_s_per_mm", "b_s",      "a_se_s_per_mm", "b_se_s", "r2",     "residual_s",
      "samples",    "L_min_mm", "L_max_mm",      "arm",    "profile"};
  for (const auto& [k, v] : *t) {
    if (!kKeys.count(std::string(k.str()))) {
      throw ConfigError(path + ": unknown key '" + std::string(kTable) + "." +
                        std::string(k.str()) + "'");
    }
  }

  // Each value with its range: a model the engine could not use is refused here, at set-up.
  const Reader r(*t, path);
  auto nonNegative = [](double v) { return v >= 0.0; };
  MotionModelFile m;
  m.fit.model.a_s_per_mm = r.number(
      "a_s_per_mm", [](double v) { return v > 0.0 && v < 1.0; }, "must be > 0 and < 1");
  m.fit.model.b_s = r.number(
      "b_s", [](double v) { return v >= 0.0 && v < 10.0; }, "must be >= 0 and < 10");
  m.fit.a_se = r.number("a_se_s_per_mm", nonNegative, "must be >= 0");
  m.fit.b_se = r.number("b_se_s", nonNegative, "must be >= 0");
  m.fit.r2 = r.number(
      "r2", [](double v) { return v >= 0.0 && v <= 1.0; }, "must be in [0, 1]");
  m.fit.residual_s = r.number("residual_s", nonNegative, "must be >= 0");
  m.fit.n = static_cast<size_t>(r.integer("samples", 3));
  m.L_min_mm = r.number("L_min_mm", nonNegative, "must be >= 0");
  m.L_max_mm = r.number(
      "L_max_mm", [&](double v) { return v >= m.L_min_mm; }, "must be >= L_min_mm");
  m.arm = r.text("arm");
  m.profile = r.text("profile");
  return m;
}

}  // namespace tele
