#include "cli/video.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "cli/common.h"

namespace dn::cli {
namespace {

cv::Mat to_bgr(const uint8_t* rgb, int width, int height, int scale) {
  const cv::Mat view(height, width, CV_8UC3, const_cast<uint8_t*>(rgb));
  cv::Mat bgr;
  cv::cvtColor(view, bgr, cv::COLOR_RGB2BGR);
  if (scale > 1) cv::resize(bgr, bgr, cv::Size(width * scale, height * scale), 0, 0, cv::INTER_NEAREST);
  return bgr;
}

}  // namespace

VideoFile::VideoFile(const std::string& path, int width, int height, double fps, int scale)
    : writer_(std::make_unique<cv::VideoWriter>()), width_(width), height_(height), scale_(scale) {
  const cv::Size size(width * scale, height * scale);
  for (const char* fourcc : {"avc1", "mp4v"}) {
    if (writer_->open(path, cv::VideoWriter::fourcc(fourcc[0], fourcc[1], fourcc[2], fourcc[3]), fps, size)) {
      codec_ = fourcc;
      return;
    }
  }
  throw CliError("cannot open a video writer for " + path + " (neither H.264 nor MPEG-4 is available)");
}

VideoFile::~VideoFile() = default;

void VideoFile::write(const uint8_t* rgb) { writer_->write(to_bgr(rgb, width_, height_, scale_)); }

void write_png(const std::string& path, const uint8_t* rgb, int width, int height, int scale) {
  if (!cv::imwrite(path, to_bgr(rgb, width, height, scale))) throw CliError("cannot write " + path);
}

}  // namespace dn::cli
