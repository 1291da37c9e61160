// libFuzzer target: what resume reads before any weight, the ckpt/latest pointer and the checkpoint's
// state.json. The input is written into a scratch run directory: the bytes before the first NUL become
// ckpt/latest, the rest ckpt/<name>/state.json (no NUL: latest names checkpoint 1200 and the whole input
// is state.json). Every input must resolve and parse or throw dn::Error; a parsed state must hold no
// counter below its "never" value. Build and run: tests/fuzz/run_fuzz.sh.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "core/error.h"
#include "core/file_io.h"
#include "train/checkpoint.h"

namespace {
namespace fs = std::filesystem;

const fs::path& scratch_run() {  // one per process: libFuzzer's -fork/-jobs workers each get their own
  static const fs::path run = [] {
    const fs::path dir = fs::temp_directory_path() / ("denoise-fuzz-ckpt-" + std::to_string(::getpid()));
    fs::create_directories(dir / "ckpt" / "1200");
    return dir;
  }();
  return run;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const size_t nul = input.find('\0');
  const fs::path& run = scratch_run();
  dn::write_file((run / "ckpt" / "latest").string(), nul == std::string_view::npos ? "1200\n" : input.substr(0, nul));
  dn::write_file((run / "ckpt" / "1200" / "state.json").string(), nul == std::string_view::npos ? input : input.substr(nul + 1));
  try {
    const std::string dir = dn::train::latest_checkpoint(run.string());
    // latest may name only a directory inside ckpt/ (the fuzzer tries "../..", "/", "." and the like).
    if (!dir.empty() && fs::path(dir).parent_path() != run / "ckpt") __builtin_trap();
    if (dir.empty()) return 0;
    (void)dn::train::read_checkpoint_env_steps(dir);
    const dn::train::CheckpointState s = dn::train::read_checkpoint_state(dir);
    if (s.env_steps < 0 || s.updates < 0 || s.episodes < 0 || s.test_rounds < 0 || s.last_train < -1 ||
        s.last_test < -1 || s.metrics_lines < -1)
      __builtin_trap();
  } catch (const dn::Error&) {
  }
  return 0;
}
