// Subcommands of the `denoise` tool; each registers itself on the CLI11 app.
#pragma once

#include <CLI/CLI.hpp>

namespace dn::cli {

void add_envs_command(CLI::App& app);
void add_rollout_command(CLI::App& app);
void add_bench_command(CLI::App& app);
void add_train_command(CLI::App& app);
void add_eval_command(CLI::App& app);
void add_visualize_command(CLI::App& app);
void add_plot_command(CLI::App& app);
void add_probe_command(CLI::App& app);
void add_regress_command(CLI::App& app);
void add_pretrain_command(CLI::App& app);

}  // namespace dn::cli
