// The small text helpers that the tools' progress lines and output files share: durations and
// numbers as text, the time, the machine a result came from, the command line, a log's last
// line, and files written whole or not at all.
//
//   std::cout << "[3/20] ETA " << tele::tools::clockText(eta_s) << "\n";       // "ETA 2:03"
//   tele::tools::writeText(out / "summary.md", "p50 " + tele::tools::fixed(p50, 3) + " ms\n");
//
// Not real-time.
#pragma once

#include <filesystem>
#include <string>

namespace tele::tools {

// A duration as "1:02:03" or "2:03".
std::string clockText(double s);
// `v` with `decimals` decimals, or "n/a" when not finite.
std::string fixed(double v, int decimals);
// The local time as 2026-12-13T10:11:12+0100.
std::string isoNow();
// This machine's host name, or "" when unknown.
std::string hostName();
// The three load averages of /proc/loadavg ("1.81 1.69 1.76").
std::string loadAverage();
// How many CPUs this process may run on (0 when unknown).
int allowedCpus();
// The command line as typed, each argument with a space or quote in it single-quoted.
std::string commandLine(int argc, char** argv);

// The last non-empty line of a log, for a one-line failure message.
std::string lastLine(const std::filesystem::path& path);
// Writes through a temporary file, so a reader never sees half a table. Throws tele::Error.
void writeText(const std::filesystem::path& path, const std::string& text);

}  // namespace tele::tools
