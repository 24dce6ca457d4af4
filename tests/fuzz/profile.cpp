// Fuzz target: the profile parser (tele::parseProfile, config/profile.hpp): TOML text and
// --set overrides.
//
// Input layout: the profile's TOML text, then each override ("section.key=value", as given to
// --set) after a NUL byte: "text\0link.delay_ms=20\0log.level=debug". At most kMaxOverrides
// overrides are taken.
//
// Bad input must be refused with a tele::ConfigError of one line; any other exception escapes
// and is reported as a crash. A profile that parses must dump (dumpProfile, what --dump-profile
// prints) to text that parses back to the same profile.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "fuzz_support.hpp"
#include "tele/config/profile.hpp"
#include "tele/core/error.hpp"

namespace {

constexpr size_t kMaxOverrides = 16;

// A refusal is one non-empty line.
void checkMessage(const tele::ConfigError& e) {
  const std::string_view what = e.what();
  if (what.empty() || what.find('\n') != std::string_view::npos) {
    std::fprintf(stderr, "ConfigError is not one line: [%s]\n", e.what());
    tele::fuzz::checkFailed("ConfigError of one line", __FILE__, __LINE__);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Split the input at its NUL bytes: the text, then the overrides.
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  size_t end = all.find('\0');
  const std::string text(all.substr(0, end));
  std::vector<std::string> overrides;
  while (end != std::string_view::npos && overrides.size() < kMaxOverrides) {
    const size_t start = end + 1;
    end = all.find('\0', start);
    overrides.emplace_back(all.substr(start, end == std::string_view::npos ? end : end - start));
  }

  tele::Profile p;
  try {
    p = tele::parseProfile(text, "fuzz.toml", overrides);
  } catch (const tele::ConfigError& e) {
    checkMessage(e);
    return 0;
  }

  // Accepted: its dump reads back as the same profile.
  const std::string dump = tele::dumpProfile(p);
  try {
    const tele::Profile back = tele::parseProfile(dump, "dump");
    TELE_FUZZ_CHECK(tele::dumpProfile(back) == dump);
  } catch (const tele::ConfigError& e) {
    std::fprintf(stderr, "the dump of an accepted profile does not parse: %s\n%s\n", e.what(),
                 dump.c_str());
    tele::fuzz::checkFailed("the dump parses back", __FILE__, __LINE__);
  }
  return 0;
}
