// The learning-curve plot: the file exists with the requested size, runs are drawn in colour, and the
// trainer's hook adds the pending row.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <unistd.h>

#include "analysis/plot.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace {

fs::path make_run(const fs::path& dir, double scale) {
  fs::create_directories(dir);
  std::ofstream out(dir / "metrics.jsonl");
  for (int i = 1; i <= 10; ++i) {
    const double s = i * 1000.0;
    out << "{\"env_steps\":" << s << ",\"train/loss/obs\":" << 100.0 / i * scale << ",\"train/loss/kl_x\":" << 3.0 + i
        << ",\"train/loss/kl_y\":" << 0.5 * i << ",\"train/loss/reward\":" << 1.0 / i << "}\n";
    if (i % 2 == 0)
      out << "{\"env_steps\":" << s << ",\"eval/return_mean\":" << 50.0 * i * scale << ",\"eval/return_min\":"
          << 40.0 * i * scale << ",\"eval/return_max\":" << 60.0 * i * scale << "}\n";
    out << "not json\n";
  }
  return dir;
}

// Pixels that are clearly coloured (not white, grey or black).
int coloured_pixels(const cv::Mat& img) {
  int n = 0;
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) {
      const cv::Vec3b p = img.at<cv::Vec3b>(r, c);
      const int hi = std::max({p[0], p[1], p[2]}), lo = std::min({p[0], p[1], p[2]});
      n += hi - lo > 80;
    }
  return n;
}

}  // namespace

TEST_CASE("plot: two runs overlaid give a PNG of the requested size with coloured curves") {
  const fs::path tmp = fs::temp_directory_path() / ("dn_plot_test_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  const auto a = dn::analysis::read_run_curves(make_run(tmp / "a", 1.0).string(), "run a");
  const auto b = dn::analysis::read_run_curves(make_run(tmp / "b", 0.5).string(), "run b");
  CHECK(a.rows.size() == 15);
  const std::string out = (tmp / "plot.png").string();
  dn::analysis::write_plot({a, b}, out, 900, 600);
  REQUIRE(fs::exists(out));
  const cv::Mat img = cv::imread(out, cv::IMREAD_COLOR);
  REQUIRE(!img.empty());
  CHECK(img.cols == 900);
  CHECK(img.rows == 600);
  CHECK(coloured_pixels(img) > 2000);
  // default size
  dn::analysis::write_plot({a}, out);
  const cv::Mat img2 = cv::imread(out, cv::IMREAD_COLOR);
  CHECK(img2.cols == 1200);
  CHECK(img2.rows == 800);
  // errors
  CHECK_THROWS_AS(dn::analysis::read_run_curves((tmp / "missing").string(), "x"), dn::Error);
  CHECK_THROWS_AS(dn::analysis::write_plot({a}, (tmp / "no_dir" / "p.png").string()), dn::Error);
  // the trainer's hook writes RUN/plot.png and never throws
  dn::analysis::write_run_plot((tmp / "a").string(), 12000, {{"eval/return_mean", 700.0}});
  CHECK(fs::exists(tmp / "a" / "plot.png"));
  CHECK(!fs::exists(tmp / "a" / "plot.png.tmp.png"));
  dn::analysis::write_run_plot((tmp / "missing").string(), 1, {});
  dn::analysis::write_run_plot("", 1, {});
  fs::remove_all(tmp);
}
