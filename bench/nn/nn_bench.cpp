// nn_bench [--threads T] [--repeats R] [--frames N[,N...]] [--json]
// Prints one line per benchmark row; with --json each line is a JSON object.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/error.h"
#include "nn/bench.h"

int main(int argc, char** argv) {
  dn::nn::BenchOptions options;
  bool json = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--json") {
      json = true;
    } else if (arg == "--threads" && has_value) {
      options.threads = std::atoi(argv[++i]);
    } else if (arg == "--repeats" && has_value) {
      options.repeats = std::atoi(argv[++i]);
    } else if (arg == "--frames" && has_value) {
      options.encoder_decoder_frames.clear();
      for (char* p = std::strtok(argv[++i], ","); p; p = std::strtok(nullptr, ",")) options.encoder_decoder_frames.push_back(std::atoll(p));
    } else {
      std::fprintf(stderr, "usage: nn_bench [--threads T] [--repeats R] [--frames N[,N...]] [--json]\n");
      return 2;
    }
  }
  try {
    for (const auto& row : dn::nn::run_nn_benchmarks(options)) {
      if (json)
        std::printf("%s\n", dn::nn::bench_row_json(row).c_str());
      else
        std::printf("%-26s frames %6lld  threads %d  %10.2f ms  %7.2f GFLOP/s\n", row.name.c_str(),
                    static_cast<long long>(row.frames), row.threads, row.ms, row.gflops);
      std::fflush(stdout);
    }
  } catch (const dn::Error& e) {
    std::fprintf(stderr, "nn_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
