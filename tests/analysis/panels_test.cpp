// The visualize command's panels: side by side, each below its label band, padded to multiples of 16.
#include <doctest/doctest.h>

#include <vector>

#include "cli/panels.h"

using dn::cli::compose_panels;
using dn::cli::Panel;
using dn::cli::PanelLayout;

namespace {

std::vector<uint8_t> solid(int w, int h, uint8_t r, uint8_t g, uint8_t b) {
  std::vector<uint8_t> img(static_cast<size_t>(w) * h * 3);
  for (size_t i = 0; i < img.size(); i += 3) img[i] = r, img[i + 1] = g, img[i + 2] = b;
  return img;
}

const uint8_t* px(const std::vector<uint8_t>& img, const PanelLayout& l, int x, int y) {
  return img.data() + (static_cast<size_t>(y) * l.width + x) * 3;
}

}  // namespace

TEST_CASE("panels: four labelled panels side by side, upscaled, padded to multiples of 16") {
  const int W = 10, H = 10, scale = 3;
  const auto red = solid(W, H, 255, 0, 0), green = solid(W, H, 0, 255, 0), blue = solid(W, H, 0, 0, 255),
             grey = solid(W, H, 128, 128, 128);
  PanelLayout l;
  const std::vector<Panel> panels{{red.data(), "observation"}, {green.data(), "reconstruction"},
                                  {blue.data(), "signal"}, {grey.data(), "noise"}};
  const auto img = compose_panels(panels, W, H, scale, 16, &l);
  CHECK(l.panel_w == 30);
  CHECK(l.panel_h == 30);
  CHECK(l.label_h == 21);
  CHECK(l.width == 128);   // 4 x 30 = 120 -> 128
  CHECK(l.height == 64);   // 21 + 30 = 51 -> 64
  REQUIRE(img.size() == static_cast<size_t>(l.width) * l.height * 3);
  const uint8_t colours[4][3] = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {128, 128, 128}};
  for (int i = 0; i < 4; ++i) {
    // every pixel of panel i is its colour (nearest-neighbour upscaling keeps them exact)
    bool all = true;
    for (int y = l.label_h; y < l.label_h + l.panel_h; ++y)
      for (int x = i * l.panel_w; x < (i + 1) * l.panel_w; ++x)
        for (int c = 0; c < 3; ++c) all = all && px(img, l, x, y)[c] == colours[i][c];
    CHECK_MESSAGE(all, "panel " << i);
    // its label band is black with some light text pixels
    int light = 0, other = 0;
    for (int y = 0; y < l.label_h; ++y)
      for (int x = i * l.panel_w; x < (i + 1) * l.panel_w; ++x) {
        const uint8_t* p = px(img, l, x, y);
        if (p[0] > 100 && p[0] == p[1] && p[1] == p[2]) ++light;
        else if (p[0] != p[1] || p[1] != p[2]) ++other;
      }
    CHECK_MESSAGE(light > 5, "label of panel " << i);
    CHECK(other == 0);  // white text on black: grey levels only
  }
  // the padding is black
  for (int y = 0; y < l.height; ++y)
    for (int x = 4 * l.panel_w; x < l.width; ++x) CHECK(px(img, l, x, y)[0] + px(img, l, x, y)[1] + px(img, l, x, y)[2] == 0);
  for (int x = 0; x < l.width; x += 7)
    for (int y = l.label_h + l.panel_h; y < l.height; ++y) CHECK(px(img, l, x, y)[1] == 0);
}

TEST_CASE("panels: different labels draw different text; the real size is 1024 x 288") {
  const auto black = solid(64, 64, 0, 0, 0);
  PanelLayout l;
  const auto a = compose_panels({{black.data(), "observation"}, {black.data(), "observation"}}, 64, 64, 4, 16, &l);
  const auto b = compose_panels({{black.data(), "observation"}, {black.data(), "noise x_0, y_t"}}, 64, 64, 4, 16);
  CHECK(l.width == 512);
  CHECK(l.height == 288);
  // first panel identical, second differs in its label band only
  bool same_first = true, differs_second = false;
  for (int y = 0; y < l.height; ++y)
    for (int x = 0; x < l.width; ++x) {
      const bool eq = px(a, l, x, y)[0] == px(b, l, x, y)[0];
      if (x < l.panel_w) same_first = same_first && eq;
      else if (!eq) {
        differs_second = true;
        CHECK(y < l.label_h);
      }
    }
  CHECK(same_first);
  CHECK(differs_second);
  const auto four = compose_panels({{black.data(), "o"}, {black.data(), "r"}, {black.data(), "s"}, {black.data(), "n"}},
                                   64, 64, 4, 16, &l);
  CHECK(l.width == 1024);
  CHECK(l.height == 288);
  CHECK(l.width % 16 == 0);
  CHECK(l.height % 16 == 0);
}
