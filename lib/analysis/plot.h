// Learning curves of runs as one PNG drawn with OpenCV: eval return (mean, min-max band) and the loss
// terms against env steps, several runs overlaid with a legend; and single panels of named (x, y) curves.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace dn::analysis {

// One logged row of metrics.jsonl: name/value pairs (env_steps among them).
using MetricsRow = std::vector<std::pair<std::string, double>>;

struct RunCurves {
  std::string label;
  std::vector<MetricsRow> rows;
};

// The rows of RUN/metrics.jsonl (lines that are not JSON objects are skipped). Throws DN_ENOTFOUND.
RunCurves read_run_curves(const std::string& run_dir, const std::string& label);

// Draw the plot: six cells (eval return, train/loss/obs, train/loss/reward, train/loss/kl_x,
// train/loss/kl_y, legend) in a 3 x 2 grid of width x height pixels, written as PNG to out_path
// (throws DN_EIO on failure).
void write_plot(const std::vector<RunCurves>& runs, const std::string& out_path, int width = 1200, int height = 800);

// One named series of (x, y) points.
struct Curve {
  std::string label;
  std::vector<double> x, y;
};

// One panel of curves against a shared x axis (captioned x_label) with a legend on the right, as PNG
// at out_path. log_y: a logarithmic y axis (points with y <= 0 are left out). Throws DN_EINVAL (no
// curves, unequal lengths, bad size), DN_EIO.
void write_curves_plot(const std::vector<Curve>& curves, const std::string& title, const std::string& x_label,
                       bool log_y, const std::string& out_path, int width = 900, int height = 600);

// The trainer's hook at each test round: RUN/plot.png from RUN/metrics.jsonl plus the not yet logged
// row `pending` at env_steps. Does nothing for an empty run_dir; never throws (a plot must not stop
// training).
void write_run_plot(const std::string& run_dir, double env_steps, const MetricsRow& pending) noexcept;

}  // namespace dn::analysis
