// Writing observation frames (uint8 HWC RGB) as MP4 video and PNG, with OpenCV.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

namespace cv {
class VideoWriter;
}

namespace dn::cli {

class VideoFile {
 public:
  // H.264 ("avc1") where the OpenCV build has it, else MPEG-4 part 2; frames are upscaled by `scale`
  // with nearest-neighbour so that pixels stay sharp. Throws CliError if no codec can be opened.
  VideoFile(const std::string& path, int width, int height, double fps, int scale);
  ~VideoFile();
  void write(const uint8_t* rgb);
  const std::string& codec() const { return codec_; }

 private:
  std::unique_ptr<cv::VideoWriter> writer_;
  int width_, height_, scale_;
  std::string codec_;
};

// Write one RGB frame as PNG, upscaled by `scale`. Throws CliError on failure.
void write_png(const std::string& path, const uint8_t* rgb, int width, int height, int scale);

}  // namespace dn::cli
