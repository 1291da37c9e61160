#include "cli/panels.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>

namespace dn::cli {

PanelLayout panel_layout(int count, int width, int height, int scale, int pad_to) {
  PanelLayout l;
  l.panel_w = width * scale;
  l.panel_h = height * scale;
  l.label_h = std::max(16, 7 * scale);
  const int pad = std::max(1, pad_to);
  l.width = (count * l.panel_w + pad - 1) / pad * pad;
  l.height = (l.label_h + l.panel_h + pad - 1) / pad * pad;
  return l;
}

std::vector<uint8_t> compose_panels(const std::vector<Panel>& panels, int width, int height, int scale, int pad_to,
                                    PanelLayout* layout_out) {
  const PanelLayout l = panel_layout(static_cast<int>(panels.size()), width, height, scale, pad_to);
  std::vector<uint8_t> out(static_cast<size_t>(l.width) * l.height * 3, 0);
  cv::Mat canvas(l.height, l.width, CV_8UC3, out.data());
  const double font_scale = 0.1 * scale;
  for (size_t i = 0; i < panels.size(); ++i) {
    const int x0 = static_cast<int>(i) * l.panel_w;
    const cv::Mat src(height, width, CV_8UC3, const_cast<uint8_t*>(panels[i].rgb));
    cv::Mat dst = canvas(cv::Rect(x0, l.label_h, l.panel_w, l.panel_h));
    cv::resize(src, dst, dst.size(), 0, 0, cv::INTER_NEAREST);
    // label, shrunk until it fits the panel width
    double fs = font_scale;
    int baseline = 0;
    cv::Size text = cv::getTextSize(panels[i].label, cv::FONT_HERSHEY_SIMPLEX, fs, 1, &baseline);
    while (text.width > l.panel_w - 6 && fs > 0.2) {
      fs *= 0.9;
      text = cv::getTextSize(panels[i].label, cv::FONT_HERSHEY_SIMPLEX, fs, 1, &baseline);
    }
    cv::Mat band = canvas(cv::Rect(x0, 0, l.panel_w, l.label_h));
    cv::putText(band, panels[i].label, {std::max(3, (l.panel_w - text.width) / 2), (l.label_h + text.height) / 2},
                cv::FONT_HERSHEY_SIMPLEX, fs, {255, 255, 255}, 1, cv::LINE_AA);
  }
  if (layout_out) *layout_out = l;
  return out;
}

}  // namespace dn::cli
