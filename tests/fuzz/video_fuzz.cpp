// libFuzzer target: the video source, on a damaged video file (an AVI or MP4 whose header or stream
// bytes the fuzzer changes). The input is written to a scratch file and decoded as the video-background
// distractor decodes it (FFmpeg through OpenCV, first 8 frames, 64x64, gray and colour). Every input must
// decode or throw dn::Error, and what decodes has the promised size. FFmpeg is not built with coverage
// instrumentation, so this is mutation of the seed files more than guided search: its numbers say how
// many damaged files were tried. Build and run: tests/fuzz/run_fuzz.sh.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>
#include <string>

#include "core/error.h"
#include "core/file_io.h"
#include "envs/distractors/video_source.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = (std::filesystem::temp_directory_path() /
                                   ("denoise-fuzz-video-" + std::to_string(::getpid()) + ".avi")).string();
  dn::write_file(path, std::string_view(reinterpret_cast<const char*>(data), size));
  for (const bool gray : {true, false}) {
    try {
      const auto video = dn::envs::read_video_frames(path, 64, 64, gray, 8);
      if (video->frames.empty() || video->frames.size() > 8) __builtin_trap();
      for (const auto& f : video->frames)
        if (f.size() != static_cast<size_t>(64 * 64 * (gray ? 1 : 3))) __builtin_trap();
    } catch (const dn::Error&) {
    }
  }
  return 0;
}
