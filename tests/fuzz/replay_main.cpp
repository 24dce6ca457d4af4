// Replays fuzz inputs through a fuzz target without libFuzzer, for the normal and sanitizer
// builds: each fuzz_replay_<target> is the target's source linked with this main, and ctest runs
// it over the target's committed corpus and regression inputs (tests/fuzz/CMakeLists.txt).
//
//   fuzz_replay_wire_decode tests/fuzz/corpus/wire_decode tests/fuzz/regressions/wire_decode
//
// Each argument is a file or a directory (its files, sorted, hidden ones skipped); a directory
// that does not exist holds no inputs (a target with no regression yet). A crash or failed check
// in the target aborts the run, after the input's name has been printed; replaying no input at
// all is an error, so that a lost corpus does not pass unnoticed.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);
extern "C" __attribute__((weak)) int LLVMFuzzerInitialize(int* argc, char*** argv);

namespace fs = std::filesystem;

namespace {

// The input files named by one argument.
std::vector<fs::path> inputsOf(const fs::path& arg) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (fs::is_regular_file(arg, ec)) {
    files.push_back(arg);
  } else if (fs::is_directory(arg, ec)) {
    for (const auto& e : fs::directory_iterator(arg)) {
      if (e.is_regular_file() && e.path().filename().string().front() != '.') {
        files.push_back(e.path());
      }
    }
    std::sort(files.begin(), files.end());
  }
  return files;
}

}  // namespace

int main(int argc, char** argv) {
  if (LLVMFuzzerInitialize != nullptr) LLVMFuzzerInitialize(&argc, &argv);
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s FILE_OR_DIR...\n", argv[0]);
    return 2;
  }
  size_t replayed = 0;
  for (int i = 1; i < argc; ++i) {
    for (const fs::path& file : inputsOf(argv[i])) {
      std::ifstream in(file, std::ios::binary);
      if (!in) {
        std::fprintf(stderr, "cannot read %s\n", file.c_str());
        return 1;
      }
      // Exactly the input's size, so that ASan catches a read past its end; never a null
      // pointer, as libFuzzer never passes one either.
      const std::vector<uint8_t> bytes{std::istreambuf_iterator<char>(in),
                                       std::istreambuf_iterator<char>()};
      static const uint8_t kEmpty = 0;
      // Printed before the run, so that a crash names its input.
      std::fprintf(stderr, "replay %s (%zu bytes)\n", file.c_str(), bytes.size());
      LLVMFuzzerTestOneInput(bytes.empty() ? &kEmpty : bytes.data(), bytes.size());
      ++replayed;
    }
  }
  if (replayed == 0) {
    std::fprintf(stderr, "no inputs found in the arguments\n");
    return 1;
  }
  std::printf("%zu inputs replayed, no crash\n", replayed);
  return 0;
}
