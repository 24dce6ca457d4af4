// What built this binary: tele's version and the git revision of its sources, for --version and
// for the result files (master.json, slave.json), so that a figure says what produced it.
//
//   std::puts(tele::versionLine("tele-demo").c_str());  // "tele-demo 0.1.0 (git 5b10ab3c1d2e)"
#pragma once

#include <string>

namespace tele {

// The project version (CMake's PROJECT_VERSION).
const char* versionString() noexcept;
// `git describe --always --dirty` of the source tree at build time, or "unknown".
const char* gitRevision() noexcept;

inline std::string versionLine(const std::string& program) {
  return program + " " + versionString() + " (git " + gitRevision() + ")";
}

}  // namespace tele
