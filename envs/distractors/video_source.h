// Natural videos for distractors: files found in a directory, decoded once per process (grayscale or
// colour, resized with INTER_LINEAR, or INTER_NEAREST on request) and shared by every env that uses them, and the per-env frame
// sequence that Denoised MDP draws from them.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"

namespace dn::envs {

// Where natural videos come from. An empty `directory` means: $DENOISE_VIDEO_DIR if set, else the
// AVI files of Debian's opencv-doc package (kBuiltinVideoDir).
struct VideoSourceConfig {
  std::string directory;
  int width = 64;
  int height = 64;
  bool grayscale = true;
  int total_frames = 1000;  // frames kept from the shuffled file list
  bool nearest = false;     // resize with INTER_NEAREST (RoboDesk's TV) instead of INTER_LINEAR
};

inline constexpr const char* kBuiltinVideoDir = "/usr/share/doc/opencv-doc/examples/data";

// The directory a config resolves to (see VideoSourceConfig).
std::string resolve_video_directory(const std::string& directory);

// Video files (by extension) in a directory, sorted by name. Throws DN_ENOTFOUND if the directory does
// not exist or holds no video file.
std::vector<std::string> list_video_files(const std::string& directory);

// Decoded frames of one file, as `channels`-byte pixels (1 = gray, 3 = RGB), row-major HWC.
struct DecodedVideo {
  int width = 0, height = 0, channels = 0;
  std::vector<std::vector<uint8_t>> frames;
};

// The first `max_frames` frames of a file, decoded and resized as decode_video does, without the cache;
// *complete (if given) says whether the file ended before max_frames. Throws DN_EIO.
std::shared_ptr<DecodedVideo> read_video_frames(const std::string& path, int width, int height, bool grayscale,
                                                int max_frames, bool nearest = false, bool* complete = nullptr);

// The first `max_frames` frames of a file, decoded and resized (INTER_LINEAR, or INTER_NEAREST if
// `nearest`); cached per process, thread-safe. Throws DN_EIO if the file cannot be opened or yields no frame.
std::shared_ptr<const DecodedVideo> decode_video(const std::string& path, int width, int height, bool grayscale,
                                                 int max_frames, bool nearest = false);

// A fixed sequence of `total_frames` frames taken from the files in a shuffled order (the list is
// reshuffled each time it is used up), as Denoised MDP's natural_imgsource does. The shuffles come from rng.
class NaturalVideo {
 public:
  NaturalVideo(const VideoSourceConfig& config, Rng& rng);

  int size() const { return static_cast<int>(frames_.size()); }
  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return channels_; }
  const uint8_t* frame(int index) const { return frames_[static_cast<size_t>(index)]; }
  const std::vector<std::string>& files() const { return files_; }

 private:
  std::vector<std::shared_ptr<const DecodedVideo>> sources_;  // keeps the cached frames alive
  std::vector<const uint8_t*> frames_;
  std::vector<std::string> files_;
  int width_, height_, channels_;
};

}  // namespace dn::envs
