#include "tele/config/cli.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <iostream>

#include "tele/core/error.hpp"
#include "tele/core/version.hpp"

namespace tele {

void addCommonOptions(CLI::App& app, CommonArgs& args) {
  app.add_option("--profile", args.profile, "Profile name (built in) or path to a .toml file")
      ->capture_default_str();
  app.add_option("--set", args.sets, "Override a profile key: section.key=value (repeatable)")
      ->take_all()
      ->allow_extra_args(false);
  app.add_option("--duration", args.duration_s, "Run for S seconds (0: until SIGINT/SIGTERM)")
      ->check(CLI::Range(0.0, 1e7));
  app.add_option("--metrics-out", args.metrics_out, "Write metrics JSON here when stopping");
  app.add_flag("--print-profile", args.print_profile, "Print the resolved profile and exit");
  app.add_option("--threading", args.threading,
                 "The master's processing policy: single or multi (as --set threading.mode=...)")
      ->check(CLI::IsMember({"single", "multi"}));
  app.add_flag("--insecure", args.insecure,
               "Plain datagrams, no authentication or encryption (lab use only: anyone who can "
               "reach the ports can command the arm)");
}

int runMain(int argc, char** argv, CLI::App& app, const std::function<int()>& body) {
  // Logs go to stderr; stdout carries status lines and summaries.
  if (!spdlog::get("tele")) spdlog::set_default_logger(spdlog::stderr_color_mt("tele"));
  app.set_version_flag(
      "--version",
      versionLine(argc > 0 ? std::filesystem::path(argv[0]).filename().string() : app.get_name()));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << app.get_name() << ": " << e.what() << "\n";
    return 2;
  }
  try {
    return body();
  } catch (const ConfigError& e) {
    std::cerr << app.get_name() << ": configuration error: " << e.what() << "\n";
    return 2;
  } catch (const Error& e) {
    std::cerr << app.get_name() << ": " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << app.get_name() << ": unexpected error: " << e.what() << "\n";
    return 1;
  }
}

void configureLogging(const Profile& p, const std::string& who) {
  spdlog::set_level(spdlog::level::from_str(p.log.level));
  spdlog::set_pattern("[%H:%M:%S.%e] [" + who + "] [%^%l%$] %v");
}

}  // namespace tele
