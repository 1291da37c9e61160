#include "envs/distractors/video_source.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/error.h"

namespace dn::envs {
namespace {

bool has_video_extension(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* known : {".avi", ".mp4", ".mkv", ".mov", ".webm", ".mpg", ".mpeg", ".m4v"})
    if (ext == known) return true;
  return false;
}

struct CacheEntry {
  std::shared_ptr<const DecodedVideo> video;
  bool complete = false;  // the whole file is decoded
};

std::mutex cache_mutex;
std::map<std::string, CacheEntry>& cache() {
  static std::map<std::string, CacheEntry> entries;
  return entries;
}

}  // namespace

std::shared_ptr<DecodedVideo> read_video_frames(const std::string& path, int width, int height, bool grayscale,
                                                int max_frames, bool nearest, bool* complete_out) {
  auto video = std::make_shared<DecodedVideo>();
  video->width = width;
  video->height = height;
  video->channels = grayscale ? 1 : 3;
  bool complete = false;
  try {
    // FFmpeg only: the other backends (GStreamer, image sequences) print noise and guess at bad files.
    cv::VideoCapture capture(path, cv::CAP_FFMPEG);
    if (!capture.isOpened()) fail(DN_EIO, "cannot open video file " + path);
    cv::Mat frame, converted, resized;
    while (static_cast<int>(video->frames.size()) < max_frames) {
      if (!capture.read(frame) || frame.empty()) {
        complete = true;
        break;
      }
      cv::cvtColor(frame, converted, grayscale ? cv::COLOR_BGR2GRAY : cv::COLOR_BGR2RGB);
      cv::resize(converted, resized, cv::Size(width, height), 0, 0, nearest ? cv::INTER_NEAREST : cv::INTER_LINEAR);
      video->frames.emplace_back(resized.data, resized.data + resized.total() * resized.elemSize());
    }
  } catch (const cv::Exception& e) {  // a damaged file can yield frames OpenCV itself refuses to convert
    fail(DN_EIO, "video file " + path + " cannot be decoded: " + e.msg);
  }
  if (video->frames.empty()) fail(DN_EIO, "video file " + path + " has no readable frame");
  if (complete_out) *complete_out = complete;
  return video;
}

std::string resolve_video_directory(const std::string& directory) {
  if (!directory.empty()) return directory;
  if (const char* from_env = std::getenv("DENOISE_VIDEO_DIR"); from_env && *from_env) return from_env;
  return kBuiltinVideoDir;
}

std::vector<std::string> list_video_files(const std::string& directory) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(directory, ec))
    fail(DN_ENOTFOUND, "video directory " + directory + " does not exist" +
                           (directory == kBuiltinVideoDir ? " (install Debian's opencv-doc, or set DENOISE_VIDEO_DIR)" : ""));
  std::vector<std::string> files;
  for (const auto& entry : fs::directory_iterator(directory, ec))
    if (entry.is_regular_file(ec) && has_video_extension(entry.path())) files.push_back(entry.path().string());
  if (ec) fail(DN_EIO, "cannot list video directory " + directory + ": " + ec.message());
  if (files.empty()) fail(DN_ENOTFOUND, "video directory " + directory + " holds no video file (.avi, .mp4, .mkv, ...)");
  std::sort(files.begin(), files.end());
  return files;
}

std::shared_ptr<const DecodedVideo> decode_video(const std::string& path, int width, int height, bool grayscale,
                                                 int max_frames, bool nearest) {
  const std::string key = path + "|" + std::to_string(width) + "x" + std::to_string(height) + (grayscale ? "|gray" : "|rgb") +
                          (nearest ? "|nearest" : "");
  std::lock_guard<std::mutex> lock(cache_mutex);
  CacheEntry& entry = cache()[key];
  if (!entry.video || (!entry.complete && static_cast<int>(entry.video->frames.size()) < max_frames)) {
    bool complete = false;
    entry.video = read_video_frames(path, width, height, grayscale, max_frames, nearest, &complete);
    entry.complete = complete;
  }
  return entry.video;
}

NaturalVideo::NaturalVideo(const VideoSourceConfig& config, Rng& rng)
    : width_(config.width), height_(config.height), channels_(config.grayscale ? 1 : 3) {
  if (config.total_frames < 1) fail(DN_EINVAL, "video total_frames must be >= 1");
  files_ = list_video_files(resolve_video_directory(config.directory));
  std::vector<std::string> order = files_;
  while (size() < config.total_frames) {
    for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[rng.below(i)]);  // Fisher-Yates
    for (const auto& path : order) {
      const int needed = config.total_frames - size();
      if (needed == 0) break;
      auto video = decode_video(path, config.width, config.height, config.grayscale, needed, config.nearest);
      const int take = std::min(needed, static_cast<int>(video->frames.size()));
      for (int f = 0; f < take; ++f) frames_.push_back(video->frames[static_cast<size_t>(f)].data());
      sources_.push_back(std::move(video));
    }
  }
}

}  // namespace dn::envs
