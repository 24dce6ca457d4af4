// motion_model.toml: what motionModelToml writes reads back exactly with readMotionModelFile, and
// a missing file, key or table, an unknown or mistyped key, and a value out of range are refused
// with a ConfigError naming the file and the key.
#include <doctest/doctest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "tele/config/motion_model_file.hpp"
#include "tele/core/error.hpp"

namespace fs = std::filesystem;
using tele::MotionModelFile;

namespace {

MotionModelFile sample() {
  MotionModelFile m;
  m.fit.model.a_s_per_mm = 0.022771234567891234;
  m.fit.model.b_s = 0.45712345678901234;
  m.fit.a_se = 5.4321e-05;
  m.fit.b_se = 0.0019283746;
  m.fit.r2 = 0.99951234;
  m.fit.residual_s = 0.0049876;
  m.fit.n = 30;
  m.L_min_mm = 2.3456;
  m.L_max_mm = 59.87654321;
  m.arm = "sim";
  m.profile = "my \"lab\" profile\\1";
  return m;
}

// A file of its own per test, written with `text`.
struct TempFile {
  fs::path path;
  explicit TempFile(const std::string& text, const std::string& name = "motion_model.toml") {
    path = fs::temp_directory_path() / ("tele_test_mmf_" + std::to_string(::getpid())) / name;
    fs::create_directories(path.parent_path());
    std::ofstream(path) << text;
  }
  ~TempFile() { fs::remove_all(path.parent_path()); }
};

// The error reading `text`, or "" when it reads.
std::string errorOf(const std::string& text) {
  const TempFile f(text);
  try {
    tele::readMotionModelFile(f.path.string());
  } catch (const tele::ConfigError& e) {
    return e.what();
  }
  return "";
}

// The sample's text with the line of `key` replaced by `line` (empty: removed).
std::string withLine(const std::string& key, const std::string& line) {
  std::string text = tele::motionModelToml(sample());
  const size_t at = text.find("\n" + key + " = ");
  REQUIRE(at != std::string::npos);
  const size_t end = text.find('\n', at + 1);
  return text.substr(0, at + 1) + (line.empty() ? "" : line + "\n") + text.substr(end + 1);
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

}  // namespace

TEST_CASE("motion_model.toml round trip: every field back exactly") {
  const MotionModelFile m = sample();
  const std::string text = tele::motionModelToml(m);
  // The header says what the file is and how a profile uses it.
  CHECK(text.rfind("# ", 0) == 0);
  CHECK(contains(text, "Fro(L) = a * L + b"));
  CHECK(contains(text, "model_file = \""));
  CHECK(contains(text, "[sync]"));
  CHECK(contains(text, "\n[motion_model]\n"));

  const TempFile f(text);
  const MotionModelFile r = tele::readMotionModelFile(f.path.string());
  CHECK(r.fit.model.a_s_per_mm == m.fit.model.a_s_per_mm);
  CHECK(r.fit.model.b_s == m.fit.model.b_s);
  CHECK(r.fit.a_se == m.fit.a_se);
  CHECK(r.fit.b_se == m.fit.b_se);
  CHECK(r.fit.r2 == m.fit.r2);
  CHECK(r.fit.residual_s == m.fit.residual_s);
  CHECK(r.fit.n == m.fit.n);
  CHECK(r.L_min_mm == m.L_min_mm);
  CHECK(r.L_max_mm == m.L_max_mm);
  CHECK(r.arm == m.arm);
  CHECK(r.profile == m.profile);
}

TEST_CASE("motion_model.toml: whole numbers are written as floats and integers are read") {
  MotionModelFile m = sample();
  m.fit.model.b_s = 1.0;
  m.fit.a_se = 0.0;
  m.L_min_mm = 2.0;
  const std::string text = tele::motionModelToml(m);
  CHECK(contains(text, "\nb_s = 1.0"));
  CHECK(contains(text, "\nL_min_mm = 2.0"));
  CHECK(errorOf(withLine("b_s", "b_s = 1")) == "");
}

TEST_CASE("a missing file, table or key is refused, naming the file and the key") {
  const std::string missing = "/nonexistent/dir/motion_model.toml";
  std::string e;
  try {
    tele::readMotionModelFile(missing);
  } catch (const tele::ConfigError& err) {
    e = err.what();
  }
  CHECK(e == "cannot read motion model file '" + missing + "'");
  CHECK(contains(errorOf("# nothing here\n"), "no [motion_model] table"));
  for (const char* key : {"a_s_per_mm", "b_s", "a_se_s_per_mm", "b_se_s", "r2", "residual_s",
                          "samples", "L_min_mm", "L_max_mm", "arm", "profile"}) {
    const std::string err = errorOf(withLine(key, ""));
    INFO(key << ": " << err);
    CHECK(
        contains(err, "motion_model.toml: key 'motion_model." + std::string(key) + "' is missing"));
  }
}

TEST_CASE("unknown keys, wrong types and bad TOML are refused") {
  CHECK(contains(errorOf(withLine("arm", "arm = \"sim\"\nlambda = 0.9")),
                 "unknown key 'motion_model.lambda'"));
  CHECK(contains(errorOf(tele::motionModelToml(sample()) + "[other]\nx = 1\n"),
                 "unknown key 'other'"));
  CHECK(contains(errorOf(withLine("a_s_per_mm", "a_s_per_mm = \"0.02\"")),
                 "key 'motion_model.a_s_per_mm' must be a number"));
  CHECK(contains(errorOf(withLine("samples", "samples = 30.0")),
                 "key 'motion_model.samples' must be an integer"));
  CHECK(contains(errorOf(withLine("arm", "arm = 1")), "key 'motion_model.arm' must be a string"));
  const std::string bad = errorOf("[motion_model\n");
  CHECK(contains(bad, "motion_model.toml:1:"));
}

TEST_CASE("non-finite and out-of-range values are refused") {
  struct Case {
    std::string key, line, expect;
  };
  const Case cases[] = {
      {"a_s_per_mm", "a_s_per_mm = nan", "is out of range: must be > 0 and < 1"},
      {"a_s_per_mm", "a_s_per_mm = inf", "is out of range"},
      {"a_s_per_mm", "a_s_per_mm = 0.0", "= 0 is out of range: must be > 0 and < 1"},
      {"a_s_per_mm", "a_s_per_mm = -0.02", "is out of range"},
      {"a_s_per_mm", "a_s_per_mm = 1.0", "is out of range"},
      {"b_s", "b_s = -0.1", "= -0.1 is out of range: must be >= 0 and < 10"},
      {"b_s", "b_s = 10.0", "is out of range"},
      {"b_s", "b_s = -inf", "is out of range"},
      {"a_se_s_per_mm", "a_se_s_per_mm = -1e-5", "must be >= 0"},
      {"b_se_s", "b_se_s = nan", "is out of range"},
      {"r2", "r2 = 1.5", "must be in [0, 1]"},
      {"residual_s", "residual_s = -0.001", "must be >= 0"},
      {"samples", "samples = 2", "= 2 is out of range: must be >= 3"},
      {"L_min_mm", "L_min_mm = -1.0", "must be >= 0"},
      {"L_max_mm", "L_max_mm = 1.0", "must be >= L_min_mm"},
  };
  for (const auto& c : cases) {
    const std::string e = errorOf(withLine(c.key, c.line));
    INFO(c.line << " -> " << e);
    CHECK(contains(e, "motion_model.toml: key 'motion_model." + c.key + "'"));
    CHECK(contains(e, c.expect));
  }
  // b = 0 is allowed (an arm with no fixed overhead).
  CHECK(errorOf(withLine("b_s", "b_s = 0.0")) == "");
}

TEST_CASE("a non-finite fit is written as TOML that reads back as an error") {
  MotionModelFile m = sample();
  m.fit.b_se = NAN;
  const std::string e = errorOf(tele::motionModelToml(m));
  CHECK(contains(e, "key 'motion_model.b_se_s'"));
}
