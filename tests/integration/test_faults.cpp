// Faults in the middle of a session (issue 6, part 5): the real tele-slave, tele-link and
// tele-master processes on loopback, started one by one so that the test can kill and restart
// each of them, and the link emulator restarted with new parameters to change the link
// mid-session (tele-link takes its parameters at start-up; a restart is itself fault 1).
//
// Every case checks the same things: nothing crashed (exit codes, no sanitizer report in any
// log); the session recovered by itself (the processes' status lines show FT samples arriving on
// the master and commands arriving on the slave again, the link "up" on both sides); no FT
// sample reached the haptic loop out of order (the master only accepts a sample newer than all
// before it, and rejects, counted, only what the link emulator reordered or duplicated); memory
// stayed flat (VmRSS of each process that lived through the faults, sampled every 250 ms); and
// the slave's watchdog stopped the arm once link_timeout_ms had passed since the last valid
// packet (at its next control tick) every time the link went away, and resumed without a jump.
//
// The sanitizer builds run these on a busy 2-core machine, where any loop can stall for tens of
// milliseconds, so no check depends on the machine's speed: counts are checked for "some", not
// "so many per second"; waits are for conditions, with deadlines that only bound a hung run; a
// stall may cost a status window, not the case.
#include <doctest/doctest.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "run_command.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/metrics_json.hpp"
#include "test_keys.hpp"
#include "test_process.hpp"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::string kBin = TELE_APPS_DIR;

// Under AddressSanitizer a process's resident memory is mostly shadow memory and the quarantine
// of freed blocks (up to 256 MB), so it grows whatever the program does; there LeakSanitizer,
// at each clean exit, checks for leaks instead.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAsan = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAsan = true;
#else
constexpr bool kAsan = false;
#endif
#else
constexpr bool kAsan = false;
#endif

// Status lines from the master and the slave this often: a window of the master's is about 200
// FT samples at 1 kHz.
constexpr double kStatusPeriodS = 0.2;
// A status window with at least this many FT samples counts as the stream flowing (30 % loss
// leaves about 140 of the 200).
constexpr long kMinWindowSamples = 20;
// A deadline that only bounds a hung run; recovery normally takes well under two seconds.
constexpr double kRecoverTimeoutS = 60.0;
// How late the slave's control tick may see the link timeout on a busy machine under a
// sanitizer (normally well under a millisecond): the watchdog's stop delay beyond the timeout.
constexpr double kTickSlackMs = 500.0;
// Memory is measured from this long after a process said it was ready: by then every buffer of
// the session (rings, frame pools, reassembly slots, the JPEG codecs' work space) is allocated
// and locked, since the engines allocate at start-up and mlockall keeps every page resident.
constexpr double kWarmupS = 2.0;
// A process that lived through the faults may have grown by at most this much after its
// warm-up, the soak's goal (tools/README.md, tele-soak). After the warm-up a case runs 3 to 7 s,
// 1000 FT samples, 1000 commands and 10 video frames of 1280x720 (230 kB of JPEG) a second,
// through one to three faults: a leak of 350 bytes per FT sample or command, or of 35 kB per
// video frame, or anything the size of a frame per fault, exceeds it. What it leaves room for is
// one-off growth: measured, 132 kB once in each process when it logs its first warning (the
// link going down), 0 to 8 kB otherwise. Slow leaks are the soak's to find.
constexpr long kRssGrowthMaxKb = 1024;

// The processes of a session.
const std::vector<std::string> kSides = {"slave", "link", "master"};

// One status line of the master or the slave; -1 for a figure the line lacks.
struct Status {
  std::string link;        // "connecting", "up", "down"
  long ft_window = -1;     // master: FT samples in the window
  long ft_lost = -1;       // master: FT samples lost so far
  long video_frames = -1;  // master: video frames decoded so far
  long commands = -1;      // slave: commands received so far
  long ft_sent = -1;       // slave: FT samples sent so far
};

// The number after `key` in `line`, or -1.
long numberAfter(const std::string& line, const std::string& key) {
  const size_t at = line.find(key);
  if (at == std::string::npos) return -1;
  const size_t from = at + key.size();
  if (from >= line.size() || !std::isdigit(static_cast<unsigned char>(line[from]))) return -1;
  return std::stol(line.substr(from));
}

// The word after `key` in `line`, or "".
std::string wordAfter(const std::string& line, const std::string& key) {
  const size_t at = line.find(key);
  if (at == std::string::npos) return "";
  const size_t from = at + key.size();
  return line.substr(from, line.find_first_of(" |,", from) - from);
}

// The status lines in `text`, in order:
//   master: "status: t=3.0s | FT delay p50 ... (143 samples) | ... | link up | lost 0 | ... |
//            video 30 frames, ..."
//   slave:  "status: t=4.6s link up commands 2955 ft sent 4017 force 0.03 N"
std::vector<Status> statusLines(const std::string& text) {
  std::vector<Status> out;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t eol = text.find('\n', pos);
    if (eol == std::string::npos) break;  // a line still being written
    const std::string line = text.substr(pos, eol - pos);
    pos = eol + 1;
    if (line.rfind("status: ", 0) != 0) continue;
    Status s;
    s.link = wordAfter(line, " link ");
    s.ft_window = numberAfter(line, "(");
    s.ft_lost = numberAfter(line, "| lost ");
    s.video_frames = numberAfter(line, "| video ");
    s.commands = numberAfter(line, " commands ");
    s.ft_sent = numberAfter(line, " ft sent ");
    out.push_back(s);
  }
  return out;
}

// Whether a log has a sanitizer's report in it.
bool hasSanitizerReport(const std::string& log) {
  for (const char* s : {"AddressSanitizer", "LeakSanitizer", "UndefinedBehaviorSanitizer",
                        "ThreadSanitizer", "runtime error:"}) {
    if (log.find(s) != std::string::npos) return true;
  }
  return false;
}

// One run of one executable: its process while it runs, what it must end with, its memory.
struct Instance {
  std::string name;  // "slave", "slave-2" for the second, ...
  std::string side;
  int number = 1;
  std::unique_ptr<tele::test::TestProcess> proc;
  // exited(0): stopped by SIGTERM; killed(SIGKILL): killed as by a crash.
  tele::ExitStatus expected_exit;
  bool stopped = false;
  int64_t ready_ns = 0;
  int64_t stopped_ns = 0;
  std::vector<std::pair<double, long>> rss_kB;  // (s since ready, VmRSS)
  [[nodiscard]] std::string metricsPath(const std::string& dir) const {
    return dir + "/" + name + ".json";
  }
};

// Where each running process's log stood at one moment: what came after is what a condition
// looks at.
struct Mark {
  std::map<std::string, std::pair<int, size_t>> at;  // side -> (instance number, log bytes)
};

// A session whose processes the test starts, kills and restarts one by one.
class FaultSession {
 public:
  explicit FaultSession(const std::string& name)
      : dir_((fs::temp_directory_path() / ("tele_faults_" + name)).string()),
        slave_port_(tele::test::freePort()),
        slave_video_port_(tele::test::freePort()),
        link_port_(tele::test::freePort()),
        link_video_port_(tele::test::freePort()) {
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }

  [[nodiscard]] const std::string& dir() const noexcept { return dir_; }

  // The arguments every process of the session gets: the profile, the link's keys (this test
  // process's own, as tele-keygen makes them) and the session's own ports.
  [[nodiscard]] std::vector<std::string> commonArgs() const {
    return {"--profile", "default",
            "--set",     "security.key_dir=" + tele::test::keyDir(),
            "--set",     "net.slave_control_port=" + std::to_string(slave_port_),
            "--set",     "net.slave_video_port=" + std::to_string(slave_video_port_),
            "--set",     "link.master_port=" + std::to_string(link_port_),
            "--set",     "link.master_video_port=" + std::to_string(link_video_port_)};
  }

  // Starts `side` ("slave", "link" or "master"; again after it was stopped: a restart on the
  // same ports) with `sets` (section.key=value) after the common arguments, and waits for its
  // ready line.
  void start(const std::string& side, const std::vector<std::string>& sets = {}) {
    REQUIRE(current(side) == nullptr);
    auto inst = std::make_unique<Instance>();
    inst->side = side;
    inst->number = ++started_[side];
    inst->name = side + (inst->number > 1 ? "-" + std::to_string(inst->number) : "");
    std::vector<std::string> argv = {kBin + "/tele-" + side};
    for (const auto& a : commonArgs()) argv.push_back(a);
    for (const auto& s : sets) argv.insert(argv.end(), {"--set", s});
    argv.insert(argv.end(), {"--metrics-out", inst->metricsPath(dir_)});
    if (side != "link") argv.insert(argv.end(), {"--status", std::to_string(kStatusPeriodS)});
    inst->proc = std::make_unique<tele::test::TestProcess>(inst->name, argv,
                                                           dir_ + "/" + inst->name + ".log");
    const bool ready = inst->proc->waitReady(120.0);
    INFO(inst->name << " log:\n" << inst->proc->log());
    REQUIRE(ready);
    inst->ready_ns = tele::nowNs();
    instances_.push_back(std::move(inst));
  }

  // Slave, link (with `link_sets`) and master, in that order, as tele-demo starts them.
  void startAll(const std::vector<std::string>& link_sets = {}) {
    start("slave");
    start("link", link_sets);
    start("master");
  }

  // Ends the running `side` with `sig`: SIGTERM is a clean stop (exit code 0, metrics written),
  // SIGKILL a crash.
  void stop(const std::string& side, int sig) {
    Instance* inst = current(side);
    REQUIRE(inst != nullptr);
    inst->expected_exit =
        sig == SIGTERM ? tele::ExitStatus::exited(0) : tele::ExitStatus::killed(sig);
    inst->proc->stop(sig, 60.0);
    inst->stopped = true;
    inst->stopped_ns = tele::nowNs();
  }

  // Master first (it reports the FT path), then the link, then the slave, as tele-demo does.
  void stopAll() {
    for (const char* side : {"master", "link", "slave"}) {
      if (current(side)) stop(side, SIGTERM);
    }
  }

  [[nodiscard]] Mark mark() const {
    Mark m;
    for (const auto& side : kSides) {
      if (const Instance* inst = current(side)) {
        m.at[side] = {inst->number, inst->proc->logSize()};
      }
    }
    return m;
  }

  // The status lines `side`'s running process wrote after `since` (all of them when it started
  // after the mark).
  [[nodiscard]] std::vector<Status> statusSince(const std::string& side, const Mark& since) const {
    const Instance* inst = current(side);
    if (!inst) return {};
    size_t from = 0;
    if (const auto it = since.at.find(side);
        it != since.at.end() && it->second.first == inst->number)
      from = it->second.second;
    return statusLines(inst->proc->log(from));
  }

  // Polls `done` every 10 ms (reading logs more often would take CPU from the processes under
  // test), sampling memory every 250 ms, until it holds (true) or `timeout_s` passed (its last
  // value); fails the test when a process ended by itself.
  template <typename Pred>
  bool waitUntil(Pred done, double timeout_s) {
    const int64_t deadline = tele::nowNs() + tele::sToNs(timeout_s);
    for (;;) {
      sample();
      if (done()) return true;
      if (tele::nowNs() > deadline) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }

  // Lets the session run for `s` seconds, sampling memory.
  void run(double s) {
    const int64_t until = tele::nowNs() + tele::sToNs(s);
    waitUntil([&] { return tele::nowNs() >= until; }, s + 1.0);
  }

  // After `since`: the master's last two status windows show the link up with FT samples
  // arriving, and the slave's last two show the link up with commands and FT samples still
  // going out and in.
  [[nodiscard]] bool flowing(const Mark& since) const {
    const std::vector<Status> m = statusSince("master", since);
    const std::vector<Status> s = statusSince("slave", since);
    if (m.size() < 2 || s.size() < 2) return false;
    for (size_t i = m.size() - 2; i < m.size(); ++i) {
      if (m[i].link != "up" || m[i].ft_window < kMinWindowSamples) return false;
    }
    const Status& a = s[s.size() - 2];
    const Status& b = s.back();
    return a.link == "up" && b.link == "up" && b.commands > a.commands && b.ft_sent > a.ft_sent;
  }
  // After `since`, `side` reported the link down.
  [[nodiscard]] bool linkDown(const std::string& side, const Mark& since) const {
    const std::vector<Status> l = statusSince(side, since);
    return std::any_of(l.begin(), l.end(), [](const Status& s) { return s.link == "down"; });
  }
  // Whether the status windows `w` show the stream flowing through the link: the link up and FT
  // samples arriving in at least three quarters of them (a stall of the machine, which a busy
  // one has now and then, may starve a window or two; a link that does not carry starves most).
  [[nodiscard]] static bool mostlyFlowing(const std::vector<Status>& w) {
    const auto good = std::count_if(w.begin(), w.end(), [](const Status& x) {
      return x.link == "up" && x.ft_window >= kMinWindowSamples;
    });
    return !w.empty() && static_cast<size_t>(good) * 4 >= w.size() * 3;
  }
  // After `since`, the master decoded at least `frames` more video frames.
  [[nodiscard]] bool videoFlowing(const Mark& since, long frames) const {
    const std::vector<Status> m = statusSince("master", since);
    return m.size() >= 2 && m.back().video_frames - m.front().video_frames >= frames;
  }

  // Kills (SIGKILL, a crash) or stops (SIGTERM) the running `side`, waits until the processes
  // still running have seen the link go down, then starts it again with `sets` and waits until
  // the session flows again.
  void restart(const std::string& side, int sig, const std::vector<std::string>& sets = {}) {
    const Mark before = mark();
    stop(side, sig);
    // Both ends have lost each other (the slave's watchdog has acted) before the side comes back.
    for (const char* other : {"master", "slave"}) {
      if (other == side) continue;
      const bool down = waitUntil([&] { return linkDown(other, before); }, kRecoverTimeoutS);
      INFO(other << " never reported the link down after " << side << " stopped; log:\n"
                 << current(other)->proc->log(0));
      REQUIRE(down);
    }
    const Mark restarted = mark();
    start(side, sets);
    waitFlowing(restarted);
  }

  // Waits until the session flows after `since`; fails with the logs when it does not.
  void waitFlowing(const Mark& since) {
    const bool ok = waitUntil([&] { return flowing(since); }, kRecoverTimeoutS);
    INFO("the session did not flow again; master log:\n"
         << current("master")->proc->log(0) << "\nslave log:\n"
         << current("slave")->proc->log(0));
    REQUIRE(ok);
  }

  // The metrics file of `side`'s instance `number` (1: the first).
  [[nodiscard]] json metrics(const std::string& side, int number = 1) const {
    for (const auto& inst : instances_) {
      if (inst->side == side && inst->number == number) {
        REQUIRE(fs::exists(inst->metricsPath(dir_)));
        return tele::readJsonFile(inst->metricsPath(dir_));
      }
    }
    FAIL("no instance " << number << " of " << side);
    return {};
  }
  // How long `side`'s instance `number` ran, from its ready line to its stop.
  [[nodiscard]] double lifetimeS(const std::string& side, int number) const {
    for (const auto& inst : instances_) {
      if (inst->side == side && inst->number == number && inst->stopped)
        return tele::nsToS(inst->stopped_ns - inst->ready_ns);
    }
    FAIL("no stopped instance " << number << " of " << side);
    return 0.0;
  }
  // Every link.json written (a killed link writes none).
  [[nodiscard]] std::vector<json> linkMetrics() const {
    std::vector<json> out;
    for (const auto& inst : instances_) {
      if (inst->side == "link" && fs::exists(inst->metricsPath(dir_)))
        out.push_back(tele::readJsonFile(inst->metricsPath(dir_)));
    }
    return out;
  }

  // After stopAll(): every process ended as it was meant to (a crash only where the test
  // killed it), no log has a sanitizer report, and the processes named in `survivors` (those
  // that lived through the faults) kept their memory flat after the warm-up.
  void checkEndings(const std::vector<std::string>& survivors) const {
    for (const auto& inst : instances_) {
      if (std::find(survivors.begin(), survivors.end(), inst->name) != survivors.end()) {
        checkMemory(*inst);
      }
      const std::string log = inst->proc->log();
      INFO(inst->name << " log:\n" << log);
      CHECK(inst->stopped);
      CHECK_FALSE(inst->proc->timedOut());
      REQUIRE(inst->proc->status());
      CHECK(*inst->proc->status() == inst->expected_exit);
      CHECK_FALSE(hasSanitizerReport(log));
      if (inst->expected_exit.ok()) CHECK(fs::exists(inst->metricsPath(dir_)));
    }
  }

 private:
  [[nodiscard]] Instance* current(const std::string& side) const {
    for (const auto& inst : instances_) {
      if (inst->side == side && !inst->stopped) return inst.get();
    }
    return nullptr;
  }

  // VmRSS of every running process, every 250 ms; a process that ended by itself fails the test.
  void sample() {
    const int64_t now = tele::nowNs();
    if (now < next_sample_ns_) return;
    next_sample_ns_ = now + tele::msToNs(250.0);
    for (const auto& inst : instances_) {
      if (inst->stopped) continue;
      INFO(inst->name << " exited by itself; log:\n" << inst->proc->log());
      REQUIRE(inst->proc->running());
      const long kB = inst->proc->rssKb();
      if (kB > 0) inst->rss_kB.emplace_back(tele::nsToS(now - inst->ready_ns), kB);
    }
  }

  static void checkMemory(const Instance& inst) {
    CAPTURE(inst.name);
    std::vector<long> after;
    for (const auto& [t, kB] : inst.rss_kB) {
      if (t >= kWarmupS) after.push_back(kB);
    }
    // Seconds of samples after the warm-up, or the check means nothing (they are taken every
    // 250 ms from this thread, which a busy machine may starve now and then; under
    // AddressSanitizer the growth is only reported).
    if (!kAsan) REQUIRE(after.size() >= 4);
    if (after.empty()) return;
    const long growth = *std::max_element(after.begin(), after.end()) - after.front();
    const std::string note = kAsan ? " (AddressSanitizer: not judged)" : "";
    MESSAGE(inst.name << ": VmRSS " << after.front() << " kB after the warm-up, growth " << growth
                      << " kB over " << inst.rss_kB.back().first - kWarmupS << " s" << note);
    if (!kAsan) CHECK(growth <= kRssGrowthMaxKb);
  }

  std::string dir_;
  uint16_t slave_port_;
  uint16_t slave_video_port_;
  uint16_t link_port_;
  uint16_t link_video_port_;
  int64_t next_sample_ns_ = 0;
  std::map<std::string, int> started_;
  std::vector<std::unique_ptr<Instance>> instances_;
};

// No FT sample reached the haptic loop out of order: the master accepted each sample index at
// most once (no more than the slave sent, when `ft_sent` is known) and rejected only samples
// that the link emulators reordered or duplicated (their to_master counts, every channel, bound
// the FT ones).
void checkFtOrder(const json& master, std::optional<uint64_t> ft_sent,
                  const std::vector<json>& links) {
  uint64_t reordered_or_duplicated = 0;
  for (const auto& l : links) {
    reordered_or_duplicated +=
        l["to_master"]["reordered"].get<uint64_t>() + l["to_master"]["duplicated"].get<uint64_t>();
  }
  if (ft_sent) CHECK(master["ft_samples_received"].get<uint64_t>() <= *ft_sent);
  CHECK(master["ft_samples_out_of_order"].get<uint64_t>() <= reordered_or_duplicated);
  CHECK(master["ft_ring_overflow"] == 0);
}

// The slave's watchdog: the arm was stopped at least `min_stops` times (once each time the link
// went away mid-run; the end of the run, the master stopping first, may add one), every time
// after its link_timeout_ms of silence and at the control tick that saw it (late by at most
// kTickSlackMs on a busy machine; engine/test_safety.cpp has the engine's own figure); it resumed
// after each stop mid-run, and without a jump: the first command after a resume was within 2 mm
// of the held pose (the master re-anchors to it).
void checkWatchdog(const json& slave, uint64_t min_stops) {
  REQUIRE(slave.contains("watchdog"));
  const json& w = slave["watchdog"];
  const double timeout_ms = w["link_timeout_ms"].get<double>();
  CHECK(slave["watchdog_stops"].get<uint64_t>() >= min_stops);
  CHECK(w["stops"] == slave["watchdog_stops"]);
  CHECK(w["stop_delay_ms"]["count"] == w["stops"]);
  if (w["stops"].get<uint64_t>() > 0) {
    CHECK(w["stop_delay_ms"]["max"].get<double>() > timeout_ms);
    CHECK(w["stop_delay_ms"]["max"].get<double>() <= timeout_ms + kTickSlackMs);
  }
  CHECK(w["resumes"].get<uint64_t>() >= min_stops);
  if (w["resume_offset_mm"]["count"].get<uint64_t>() > 0) {
    CHECK(w["resume_offset_mm"]["max"].get<double>() < 2.0);
  }
}

// The master's end of the link was up when it stopped (it stops first).
void checkMasterLinkUp(const json& master) {
  CHECK(master["link"]["state"] == "up");
  CHECK(master["link_state"] == "up");
}

}  // namespace

TEST_CASE("the link relay killed mid-run and restarted on the same ports: the session recovers") {
  FaultSession s("link_kill");
  s.startAll();
  s.waitFlowing(Mark{});
  s.run(kWarmupS);
  s.restart("link", SIGKILL);
  s.run(2.0);
  s.stopAll();
  s.checkEndings({"slave", "master"});

  const json m = s.metrics("master");
  const json sl = s.metrics("slave");
  checkFtOrder(m, sl["ft_samples_sent"].get<uint64_t>(), s.linkMetrics());
  CHECK(m["ft_samples_out_of_order"] == 0);  // this link neither reorders nor duplicates
  CHECK(m["ft_stream_resets"] == 0);         // the same slave: its FT indices went on
  CHECK(m["reanchors"].get<uint64_t>() >= 1);
  // The new relay's slave-side socket is a new sender, taken over once the old one was silent.
  CHECK(sl["link"]["master_changes"].get<uint64_t>() >= 2);
  checkMasterLinkUp(m);
  checkWatchdog(sl, 1);
  // The restarted relay carried both ways (how much in its 2 s is the machine's speed).
  const json l2 = s.metrics("link", 2);
  CHECK(l2["to_slave"]["forwarded"].get<uint64_t>() > 0);
  CHECK(l2["to_master"]["forwarded"].get<uint64_t>() > 0);
}

TEST_CASE("30 % packet loss mid-run: FT and commands keep flowing, the session recovers") {
  FaultSession s("loss");
  s.startAll();
  s.waitFlowing(Mark{});
  s.run(kWarmupS);
  s.restart("link", SIGTERM, {"link.loss=0.3"});
  const Mark lossy = s.mark();
  s.run(3.0);
  // Through the lossy link the master still got most of the stream, the slave the commands.
  REQUIRE(
      s.waitUntil([&] { return s.statusSince("master", lossy).size() >= 5; }, kRecoverTimeoutS));
  const std::vector<Status> ml = s.statusSince("master", lossy);
  CHECK(FaultSession::mostlyFlowing(ml));
  s.restart("link", SIGTERM);
  s.run(2.0);
  s.stopAll();
  s.checkEndings({"slave", "master"});

  const json m = s.metrics("master");
  const json sl = s.metrics("slave");
  checkFtOrder(m, sl["ft_samples_sent"].get<uint64_t>(), s.linkMetrics());
  CHECK(m["ft_samples_out_of_order"] == 0);
  checkMasterLinkUp(m);
  checkWatchdog(sl, 2);
  // The lossy relay dropped about 30 % each way.
  const json l2 = s.metrics("link", 2);
  CHECK(l2["to_slave"]["config"]["loss"] == doctest::Approx(0.3));
  for (const char* dir : {"to_slave", "to_master"}) {
    CAPTURE(dir);
    // How many datagrams passed in the lossy phase is the machine's speed; the share dropped is
    // the link's, within 0.06 or 5 binomial standard deviations, whichever is wider.
    const double received = l2[dir]["received"].get<double>();
    const double dropped = l2[dir]["dropped_loss"].get<double>();
    CAPTURE(received);
    CAPTURE(dropped);
    REQUIRE(received > 100);
    const double tolerance = std::max(0.06, 5.0 * std::sqrt(0.3 * 0.7 / received));
    CHECK(std::abs(dropped / received - 0.3) <= tolerance);
  }
  CHECK(m["ft_samples_lost"].get<uint64_t>() > 0);
}

TEST_CASE("reordered and duplicated packets mid-run: only newer FT samples reach the haptic loop") {
  FaultSession s("reorder");
  s.startAll();
  s.waitFlowing(Mark{});
  s.run(kWarmupS);
  s.restart("link", SIGTERM, {"link.reorder=0.2", "link.duplicate=0.1"});
  s.run(3.0);
  s.restart("link", SIGTERM);
  s.run(2.0);
  s.stopAll();
  s.checkEndings({"slave", "master"});

  const json m = s.metrics("master");
  const json sl = s.metrics("slave");
  const std::vector<json> links = s.linkMetrics();
  checkFtOrder(m, sl["ft_samples_sent"].get<uint64_t>(), links);
  // The reordering relay did reorder and duplicate, and the master refused what came late or
  // twice; the slave likewise refused late and repeated commands.
  const json l2 = s.metrics("link", 2);
  CHECK(l2["to_master"]["reordered"].get<uint64_t>() > 0);
  CHECK(l2["to_master"]["duplicated"].get<uint64_t>() > 0);
  CHECK(m["ft_samples_out_of_order"].get<uint64_t>() > 0);
  CHECK(sl["rejected"]["out_of_order"].get<uint64_t>() > 0);
  CHECK(sl["commands_received"].get<uint64_t>() <= m["commands_sent"].get<uint64_t>());
  checkMasterLinkUp(m);
  checkWatchdog(sl, 2);
}

TEST_CASE("bandwidth capped below the video rate mid-run: FT keeps priority, video comes back") {
  // 1280x720 JPEG at quality 90 and 10 fps is about 230 kB a frame, 19 Mbit/s.
  constexpr double kCapMbps = 8.0;
  FaultSession s("bandwidth");
  s.startAll();
  s.waitFlowing(Mark{});
  s.run(kWarmupS);
  s.restart("link", SIGTERM,
            {"link.bandwidth_mbps=" + std::to_string(kCapMbps), "link.burst_kb=64"});
  const Mark capped = s.mark();
  s.run(3.0);
  // Through the bottleneck the FT stream lost nothing: it passes ahead of the video.
  REQUIRE(
      s.waitUntil([&] { return s.statusSince("master", capped).size() >= 5; }, kRecoverTimeoutS));
  const std::vector<Status> mc = s.statusSince("master", capped);
  CHECK(mc.back().ft_lost == mc.front().ft_lost);
  CHECK(FaultSession::mostlyFlowing(mc));
  s.restart("link", SIGTERM);
  // Full frames again once the cap is gone.
  const Mark uncapped = s.mark();
  CHECK(s.waitUntil([&] { return s.videoFlowing(uncapped, 5); }, kRecoverTimeoutS));
  s.run(1.0);
  s.stopAll();
  s.checkEndings({"slave", "master"});

  const json m = s.metrics("master");
  const json sl = s.metrics("slave");
  checkFtOrder(m, sl["ft_samples_sent"].get<uint64_t>(), s.linkMetrics());
  CHECK(m["ft_samples_out_of_order"] == 0);
  checkMasterLinkUp(m);
  checkWatchdog(sl, 2);
  // The capped relay held the video to the cap: it dropped at its queue, and forwarded no more
  // than the cap, the bucket's 64 kB and the control channel's datagrams allow (those pass
  // uncharged: 1000 FT samples, 100 arm states and 50 heartbeats a second, about 1.3 Mbit/s).
  const json l2 = s.metrics("link", 2);
  CHECK(l2["to_master"]["config"]["bandwidth_mbps"] == doctest::Approx(kCapMbps));
  constexpr double kControlMbps = 2.0;
  const double forwarded_bits = 8.0 * l2["to_master"]["bytes_forwarded"].get<double>();
  const double received_bits = 8.0 * l2["to_master"]["bytes_received"].get<double>();
  const double allowed_bits =
      (kCapMbps + kControlMbps) * 1e6 * s.lifetimeS("link", 2) + 8.0 * 64.0 * 1024.0;
  MESSAGE("capped relay: received " << received_bits / 1e6 << " Mbit, forwarded "
                                    << forwarded_bits / 1e6 << " Mbit, allowed "
                                    << allowed_bits / 1e6 << " Mbit");
  CHECK(forwarded_bits <= allowed_bits);
  // The cap bit (dropped at the queue, well under what came in) when the slave offered more than
  // it lets through; a slave slowed by a sanitizer on a busy machine may encode fewer frames.
  if (received_bits > 1.25 * allowed_bits) {
    CHECK(l2["to_master"]["dropped_queue"].get<uint64_t>() > 0);
    CHECK(forwarded_bits < 0.8 * received_bits);
  }
}

TEST_CASE("the slave killed mid-run and started again: the master takes its new stream") {
  FaultSession s("slave_kill");
  s.startAll();
  s.waitFlowing(Mark{});
  s.run(kWarmupS);
  s.restart("slave", SIGKILL);
  s.run(2.0);
  s.stopAll();
  s.checkEndings({"link", "master"});

  const json m = s.metrics("master");
  const json s2 = s.metrics("slave", 2);
  // The new slave's FT indices start again from 0: a new stream, not out-of-order samples.
  CHECK(m["ft_stream_resets"].get<uint64_t>() >= 1);
  // (What the killed slave sent is not known: it wrote no metrics.)
  checkFtOrder(m, std::nullopt, s.linkMetrics());
  CHECK(m["ft_samples_out_of_order"] == 0);
  CHECK(m["reanchors"].get<uint64_t>() >= 1);
  checkMasterLinkUp(m);
  CHECK(s2["commands_received"].get<uint64_t>() > 0);
  CHECK(s2["ft_samples_sent"].get<uint64_t>() > 0);
  CHECK(s2["link"]["master_changes"] == 1);
  checkWatchdog(s2, 0);  // its link never went away mid-run: only the end may have stopped it
  // The master opened a new session with the new slave on each channel: rekeyed. (The new
  // slave counts what the master sealed for the old one as auth_rejected until then.)
  CHECK(m["security"]["control"]["sessions"].get<uint64_t>() >= 2);
  CHECK(m["security"]["video"]["sessions"].get<uint64_t>() >= 2);
}

TEST_CASE("the master killed mid-run and started again: the slave obeys the new master") {
  FaultSession s("master_kill");
  s.startAll();
  s.waitFlowing(Mark{});
  s.run(kWarmupS);
  s.restart("master", SIGKILL);
  s.run(2.0);
  s.stopAll();
  s.checkEndings({"slave", "link"});

  const json m2 = s.metrics("master", 2);
  const json sl = s.metrics("slave");
  checkFtOrder(m2, sl["ft_samples_sent"].get<uint64_t>(), s.linkMetrics());
  CHECK(m2["ft_samples_out_of_order"] == 0);
  CHECK(m2["ft_delay_ms"]["count"].get<uint64_t>() > 0);
  checkMasterLinkUp(m2);
  checkWatchdog(sl, 1);
  // The slave confirmed a new session with the new master (rekeyed), on each channel.
  CHECK(sl["security"]["control"]["sessions"].get<uint64_t>() >= 2);
  CHECK(sl["security"]["video"]["sessions"].get<uint64_t>() >= 2);
  CHECK(m2["security"]["control"]["sessions"].get<uint64_t>() >= 1);
  // The relay took the new master's address once the old one had been silent.
  const json l = s.metrics("link");
  CHECK(l["channels"]["control"]["master_changes"].get<uint64_t>() >= 2);
}
