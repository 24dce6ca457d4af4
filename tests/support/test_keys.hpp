// A key directory for the link security of engines under test: made once per test process
// (master.key, master.pub, slave.key, slave.pub in a fresh temporary directory).
//
//   Profile p = loadProfile("default", {"security.key_dir=" + tele::test::keyDir()});
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

#include "tele/net/secure_session.hpp"

namespace tele::test {

inline const std::string& keyDir() {
  static const std::string dir = [] {
    const auto d =
        std::filesystem::temp_directory_path() / ("tele-test-keys-" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);
    net::writeKeyDir(d.string());
    return d.string();
  }();
  return dir;
}

}  // namespace tele::test
