// Side-by-side labelled panels of same-sized RGB frames (the visualize command's video frames and strips).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace dn::cli {

struct Panel {
  const uint8_t* rgb;  // width x height x 3, HWC
  std::string label;
};

// The layout of compose_panels: each panel upscaled by `scale` (nearest neighbour) to a square of
// panel_w x panel_h, below a label band of label_h rows (white text on black), side by side with
// no gap; the whole padded with black on the right and bottom to multiples of pad_to.
struct PanelLayout {
  int panel_w = 0, panel_h = 0, label_h = 0, width = 0, height = 0;
};

PanelLayout panel_layout(int count, int width, int height, int scale, int pad_to);

// Compose the panels as one RGB image (layout.width x layout.height x 3).
std::vector<uint8_t> compose_panels(const std::vector<Panel>& panels, int width, int height, int scale, int pad_to,
                                    PanelLayout* layout = nullptr);

}  // namespace dn::cli
