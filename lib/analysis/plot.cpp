#include "analysis/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dn::analysis {
namespace {

// Run colours (BGR), cycled.
const cv::Scalar kColors[] = {{200, 110, 30}, {40, 120, 240}, {60, 170, 60}, {50, 50, 210}, {170, 90, 150},
                              {80, 100, 140}, {190, 120, 220}, {120, 120, 120}, {30, 190, 190}, {200, 190, 40}};
constexpr int kColorCount = sizeof kColors / sizeof kColors[0];

bool find(const MetricsRow& row, const std::string& name, double& value) {
  for (const auto& [k, v] : row)
    if (k == name) {
      value = v;
      return std::isfinite(v);
    }
  return false;
}

struct Series {
  std::vector<double> x, y, lo, hi;  // lo/hi empty unless a band is drawn
};

// How a cell reads and draws its axes: the x entry's name and caption; a log y axis plots log10 of the
// values (points <= 0 left out) and labels the ticks with the values themselves.
struct CellStyle {
  std::string x_name = "env_steps", x_label = "env steps";
  bool log_y = false;
};

Series series(const RunCurves& run, const std::string& name, const std::string& lo_name, const std::string& hi_name,
              const CellStyle& style) {
  Series s;
  for (const MetricsRow& row : run.rows) {
    double x, y, lo, hi;
    if (!find(row, style.x_name, x) || !find(row, name, y)) continue;
    if (style.log_y && !(y > 0)) continue;
    const auto ty = [&](double v) { return style.log_y ? std::log10(std::max(v, y * 1e-12)) : v; };
    s.x.push_back(x);
    s.y.push_back(ty(y));
    if (!lo_name.empty()) {
      s.lo.push_back(ty(find(row, lo_name, lo) ? lo : y));
      s.hi.push_back(ty(find(row, hi_name, hi) ? hi : y));
    }
  }
  return s;
}

std::string tick_label(double v) {
  char buf[32];
  const double a = std::fabs(v);
  if (a >= 1e3 && a < 1e6) std::snprintf(buf, sizeof buf, "%.4gk", v / 1000);
  else if (a >= 1e6 && a < 1e9) std::snprintf(buf, sizeof buf, "%.4gM", v / 1e6);
  else std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

// A "nice" tick step for the range (1, 2 or 5 times a power of ten, about 4 ticks).
double nice_step(double range) {
  const double raw = range / 4, p = std::pow(10.0, std::floor(std::log10(raw))), m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

void draw_cell(cv::Mat& img, const cv::Rect& cell, const std::string& title, const std::vector<RunCurves>& runs,
               const std::string& name, const std::string& lo_name = "", const std::string& hi_name = "",
               const CellStyle& style = {}) {
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  cv::putText(img, title, {cell.x + 60, cell.y + 24}, font, 0.55, {0, 0, 0}, 1, cv::LINE_AA);
  const cv::Rect area(cell.x + 60, cell.y + 36, cell.width - 80, cell.height - 76);
  cv::rectangle(img, area, {0, 0, 0}, 1);
  std::vector<Series> all;
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const RunCurves& r : runs) {
    all.push_back(series(r, name, lo_name, hi_name, style));
    const Series& s = all.back();
    for (size_t i = 0; i < s.x.size(); ++i) {
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min({y0, s.y[i], s.lo.empty() ? s.y[i] : s.lo[i]});
      y1 = std::max({y1, s.y[i], s.hi.empty() ? s.y[i] : s.hi[i]});
    }
  }
  if (!std::isfinite(x0)) {
    cv::putText(img, "no data yet", {area.x + area.width / 2 - 50, area.y + area.height / 2}, font, 0.5,
                {120, 120, 120}, 1, cv::LINE_AA);
    return;
  }
  if (x1 - x0 < 1e-9) x0 -= 1, x1 += 1;
  if (y1 - y0 < 1e-9 * std::max(1.0, std::fabs(y0))) y0 -= 0.5 + std::fabs(y0) * 0.05, y1 += 0.5 + std::fabs(y1) * 0.05;
  const double pad = (y1 - y0) * 0.05;
  y0 -= pad, y1 += pad;
  auto px = [&](double x, double y) {
    return cv::Point(area.x + static_cast<int>(std::lround((x - x0) / (x1 - x0) * (area.width - 1))),
                     area.y + static_cast<int>(std::lround((y1 - y) / (y1 - y0) * (area.height - 1))));
  };
  // grid and tick labels
  for (int axis = 0; axis < 2; ++axis) {
    const double lo = axis ? y0 : x0, hi = axis ? y1 : x1, step = nice_step(hi - lo);
    for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step) {
      const cv::Point p = axis ? px(x0, v) : px(v, y0);
      const double shown = std::fabs(v) < 1e-9 * step ? 0.0 : v;
      const std::string label = tick_label(axis && style.log_y ? std::pow(10.0, shown) : shown);
      if (axis) {
        cv::line(img, {area.x, p.y}, {area.x + area.width - 1, p.y}, {225, 225, 225}, 1);
        cv::putText(img, label, {cell.x + 4, p.y + 4}, font, 0.38, {60, 60, 60}, 1, cv::LINE_AA);
      } else {
        cv::line(img, {p.x, area.y}, {p.x, area.y + area.height - 1}, {225, 225, 225}, 1);
        cv::putText(img, label, {p.x - 14, area.y + area.height + 16}, font, 0.38, {60, 60, 60}, 1, cv::LINE_AA);
      }
    }
  }
  cv::rectangle(img, area, {0, 0, 0}, 1);
  cv::putText(img, style.x_label, {area.x + area.width / 2 - 30, area.y + area.height + 34}, font, 0.42, {60, 60, 60}, 1,
              cv::LINE_AA);
  // spread bands (translucent), then lines and points
  for (size_t r = 0; r < all.size(); ++r) {
    const Series& s = all[r];
    if (s.lo.size() < 1) continue;
    std::vector<cv::Point> poly;
    for (size_t i = 0; i < s.x.size(); ++i) poly.push_back(px(s.x[i], s.hi[i]));
    for (size_t i = s.x.size(); i-- > 0;) poly.push_back(px(s.x[i], s.lo[i]));
    cv::Mat overlay = img.clone();
    cv::fillPoly(overlay, std::vector<std::vector<cv::Point>>{poly}, kColors[r % kColorCount]);
    if (s.x.size() == 1) cv::line(overlay, poly[0], poly[1], kColors[r % kColorCount], 3);
    cv::addWeighted(overlay, 0.25, img, 0.75, 0, img);
  }
  for (size_t r = 0; r < all.size(); ++r) {
    const Series& s = all[r];
    const cv::Scalar color = kColors[r % kColorCount];
    for (size_t i = 0; i + 1 < s.x.size(); ++i)
      cv::line(img, px(s.x[i], s.y[i]), px(s.x[i + 1], s.y[i + 1]), color, 2, cv::LINE_AA);
    if (s.x.size() < 30)
      for (size_t i = 0; i < s.x.size(); ++i) cv::circle(img, px(s.x[i], s.y[i]), 3, color, cv::FILLED, cv::LINE_AA);
  }
}

// imwrite's errors (an exception for some, false for others) as one DN_EIO naming the file.
void write_png(const cv::Mat& img, const std::string& out_path) {
  bool ok = false;
  try {
    ok = cv::imwrite(out_path, img);
  } catch (const cv::Exception& e) {
    fail(DN_EIO, "cannot write " + out_path + ": " + e.what());
  }
  if (!ok) fail(DN_EIO, "cannot write " + out_path);
}

}  // namespace

RunCurves read_run_curves(const std::string& run_dir, const std::string& label) {
  const std::filesystem::path path = std::filesystem::path(run_dir) / "metrics.jsonl";
  std::ifstream in(path);
  if (!in) fail(DN_ENOTFOUND, "cannot read " + path.string());
  RunCurves run;
  run.label = label;
  std::string line;
  while (std::getline(in, line)) {
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (!j.is_object()) continue;
    MetricsRow row;
    for (const auto& [k, v] : j.items())
      if (v.is_number()) row.emplace_back(k, v.get<double>());
    run.rows.push_back(std::move(row));
  }
  return run;
}

void write_plot(const std::vector<RunCurves>& runs, const std::string& out_path, int width, int height) {
  if (width < 300 || height < 200 || width > 10000 || height > 10000)
    fail(DN_EINVAL, "plot: width and height must be in 300..10000 and 200..10000");
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int cw = width / 3, ch = height / 2;
  auto cell = [&](int i) { return cv::Rect((i % 3) * cw, (i / 3) * ch, cw, ch); };
  draw_cell(img, cell(0), "eval return (mean, min-max)", runs, "eval/return_mean", "eval/return_min", "eval/return_max");
  draw_cell(img, cell(1), "train/loss/obs", runs, "train/loss/obs");
  draw_cell(img, cell(2), "train/loss/reward", runs, "train/loss/reward");
  draw_cell(img, cell(3), "train/loss/kl_x", runs, "train/loss/kl_x");
  draw_cell(img, cell(4), "train/loss/kl_y", runs, "train/loss/kl_y");
  // legend
  const cv::Rect legend = cell(5);
  cv::putText(img, "runs", {legend.x + 30, legend.y + 24}, cv::FONT_HERSHEY_SIMPLEX, 0.55, {0, 0, 0}, 1, cv::LINE_AA);
  for (size_t r = 0; r < runs.size(); ++r) {
    const int y = legend.y + 50 + static_cast<int>(r) * 24;
    if (y > legend.y + legend.height - 10) break;
    cv::line(img, {legend.x + 30, y - 5}, {legend.x + 60, y - 5}, kColors[r % kColorCount], 3, cv::LINE_AA);
    std::string label = runs[r].label;
    if (label.size() > 40) label = "..." + label.substr(label.size() - 37);
    cv::putText(img, label, {legend.x + 70, y}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  }
  write_png(img, out_path);
}

void write_run_plot(const std::string& run_dir, double env_steps, const MetricsRow& pending) noexcept {
  if (run_dir.empty()) return;
  try {
    RunCurves run = read_run_curves(run_dir, std::filesystem::path(run_dir).filename().string());
    MetricsRow row{{"env_steps", env_steps}};
    row.insert(row.end(), pending.begin(), pending.end());
    run.rows.push_back(std::move(row));
    const std::string out = (std::filesystem::path(run_dir) / "plot.png").string();
    const std::string tmp = out + ".tmp.png";
    write_plot({run}, tmp);
    std::filesystem::rename(tmp, out);
  } catch (...) {
    // a missing or unwritable plot never stops training
  }
}

void write_curves_plot(const std::vector<Curve>& curves, const std::string& title, const std::string& x_label,
                       bool log_y, const std::string& out_path, int width, int height) {
  if (width < 300 || height < 200 || width > 10000 || height > 10000)
    fail(DN_EINVAL, "plot: width and height must be in 300..10000 and 200..10000");
  if (curves.empty()) fail(DN_EINVAL, "plot: no curves");
  std::vector<RunCurves> runs;
  for (const Curve& c : curves) {
    if (c.x.size() != c.y.size()) fail(DN_EINVAL, "plot: curve " + c.label + " has unequal x and y lengths");
    RunCurves r;
    r.label = c.label;
    for (size_t i = 0; i < c.x.size(); ++i) r.rows.push_back(MetricsRow{{"x", c.x[i]}, {"y", c.y[i]}});
    runs.push_back(std::move(r));
  }
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int legend_width = std::min(280, width / 3);
  CellStyle style;
  style.x_name = "x";
  style.x_label = x_label;
  style.log_y = log_y;
  draw_cell(img, cv::Rect(0, 0, width - legend_width, height), log_y ? title + " (log scale)" : title, runs, "y", "", "",
            style);
  const int lx = width - legend_width;
  for (size_t r = 0; r < runs.size(); ++r) {
    const int y = 60 + static_cast<int>(r) * 24;
    if (y > height - 10) break;
    cv::line(img, {lx, y - 5}, {lx + 30, y - 5}, kColors[r % kColorCount], 3, cv::LINE_AA);
    std::string label = runs[r].label;
    if (label.size() > 28) label = "..." + label.substr(label.size() - 25);
    cv::putText(img, label, {lx + 40, y}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  }
  write_png(img, out_path);
}

}  // namespace dn::analysis
