// Command-line options every tele executable shares: --profile, --set, --duration,
// --metrics-out, --print-profile, --threading, --insecure; and the one-line error path of main().
//
//   CLI::App app{"tele-slave"};
//   tele::CommonArgs args;
//   tele::addCommonOptions(app, args);
//   return tele::runMain(argc, argv, app, [&] { tele::Profile p = args.load(); ...; return 0; });
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

#include "tele/config/profile.hpp"

namespace tele {

struct CommonArgs {
  std::string profile = "default";
  std::vector<std::string> sets;
  double duration_s = 0.0;  // 0: until SIGINT/SIGTERM
  std::string metrics_out;
  bool print_profile = false;
  std::string threading;  // --threading: applied after the --set overrides
  bool insecure = false;  // --insecure: security.insecure=true, after the --set overrides

  // Loads the profile with the overrides. Throws tele::ConfigError.
  [[nodiscard]] Profile load() const { return loadProfile(profile, overrides()); }
  // The --set overrides, then --threading's and --insecure's.
  [[nodiscard]] std::vector<std::string> overrides() const {
    std::vector<std::string> all = sets;
    if (!threading.empty()) all.push_back("threading.mode=" + threading);
    if (insecure) all.push_back("security.insecure=true");
    return all;
  }
};

void addCommonOptions(CLI::App& app, CommonArgs& args);

// Parses the command line and runs `body`; a tele::Error or a CLI error becomes one line on
// stderr and a non-zero exit code. Adds --version (tele's version and git revision, exit 0).
int runMain(int argc, char** argv, CLI::App& app, const std::function<int()>& body);

// Sets spdlog's level and pattern from the profile (prefixing lines with `who`).
void configureLogging(const Profile& p, const std::string& who);

}  // namespace tele
