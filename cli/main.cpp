// denoise: the command-line tool. It is built only on the public C API (include/denoise/).
#include <cstdio>
#include <string>

#include "cli/commands.h"
#include "cli/common.h"

int main(int argc, char** argv) {
  CLI::App app{"denoise: Denoised MDP world models, environments and tools"};
  app.set_version_flag("--version", std::string("denoise ") + dn_version_string());
  app.require_subcommand(1);
  // One line per failure, as scripts expect.
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return std::string("denoise: ") + e.what() + " (see --help)\n";
  });
  dn::cli::add_envs_command(app);
  dn::cli::add_rollout_command(app);
  dn::cli::add_train_command(app);
  dn::cli::add_eval_command(app);
  dn::cli::add_visualize_command(app);
  dn::cli::add_plot_command(app);
  dn::cli::add_probe_command(app);
  dn::cli::add_regress_command(app);
  dn::cli::add_pretrain_command(app);
  dn::cli::add_bench_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const dn::cli::CliError& e) {
    std::fprintf(stderr, "denoise: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "denoise: %s\n", e.what());
    return 1;
  }
  return 0;
}
