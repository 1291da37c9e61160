// denoise plot: learning curves of one or more runs (eval return with its spread, loss terms) as a PNG.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {
namespace {

struct PlotOptions {
  std::vector<std::string> runs, labels;
  std::string out;
  int width = 1200, height = 800;
};

void run_plot(const PlotOptions& o) {
  if (!o.labels.empty() && o.labels.size() != o.runs.size())
    throw CliError("give one --label per --run (" + std::to_string(o.runs.size()) + " runs, " +
                   std::to_string(o.labels.size()) + " labels)");
  std::vector<const char*> runs, labels;
  for (const auto& r : o.runs) runs.push_back(r.c_str());
  for (const auto& l : o.labels) labels.push_back(l.c_str());
  dn_plot_params p;
  dn_plot_params_init(&p);
  p.width = o.width;
  p.height = o.height;
  p.labels = labels.empty() ? nullptr : labels.data();
  check(dn_plot_runs(runs.data(), runs.size(), o.out.c_str(), &p));
  std::fprintf(stderr, "wrote %s (%d x %d)\n", o.out.c_str(), o.width, o.height);
}

}  // namespace

void add_plot_command(CLI::App& app) {
  auto o = std::make_shared<PlotOptions>();
  auto* cmd = app.add_subcommand("plot", "Plot eval return and loss terms against env steps for runs");
  cmd->add_option("--run", o->runs, "Run directory (repeat to overlay runs)")->required();
  cmd->add_option("--label", o->labels, "Legend entry per --run (default: the run paths)");
  cmd->add_option("--out", o->out, "Output PNG")->required();
  cmd->add_option("--width", o->width, "Image width")->check(CLI::Range(300, 10000))->capture_default_str();
  cmd->add_option("--height", o->height, "Image height")->check(CLI::Range(200, 10000))->capture_default_str();
  cmd->callback([o] { run_plot(*o); });
}

}  // namespace dn::cli
