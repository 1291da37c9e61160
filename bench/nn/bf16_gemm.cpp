// bf16_gemm: does bf16 GEMM with fp32 accumulation pay on this CPU? (issue 22, item 3)
//
// Times, side by side in one process, the matrix products that dominate the paper-size updates in three
// forms: Eigen fp32 (what lib/nn ran before nn::gemm moved to oneDNN), oneDNN's fp32 matmul, and oneDNN's
// bf16 matmul (bf16 inputs, fp32 accumulation and output; the inputs converted beforehand, untimed).
// Prints per shape the median milliseconds and the ratios to Eigen fp32. Debian: libdnnl-dev (oneDNN 2.6).
//
//   bench/nn/bf16_gemm [--quick] [--threads T] [--repeats R]
#include <Eigen/Core>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include <oneapi/dnnl/dnnl.hpp>
#include <omp.h>

#include "nn/bench.h"

namespace {

using MatR = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

double median_ms(int repeats, const std::function<void()>& run) { return dn::nn::time_runs(repeats, run).median; }

struct Shape {
  const char* what;
  int64_t m, k, n;
};

}  // namespace

int main(int argc, char** argv) {
  int threads = 1, repeats = 7;
  bool quick = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--quick")) quick = true;
    else if (i + 1 < argc && !std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[++i]);
    else if (i + 1 < argc && !std::strcmp(argv[i], "--repeats")) repeats = std::atoi(argv[++i]);
  }
  omp_set_num_threads(threads);
  Eigen::setNbThreads(threads);
  // The products of a paper-size (50 x 50) update, as lib/nn shapes them (convolutions per chunk of frames).
  const std::vector<Shape> paper = {
      {"encoder/decoder Linear, 2500 rows", 2500, 1024, 1024},
      {"deconv0 chunk (3200 cols from 1024 ch)", 3200, 1024, 81},
      {"conv1 chunk (64 ch, K 512)", 64, 512, 392},
      {"conv3 chunk (256 ch, K 2048)", 256, 2048, 128},
      {"policy MLP layer, 2500 states", 2500, 400, 400},
      {"posterior hidden, batch 50", 50, 1264, 240},
  };
  // --quick: the quick preset's products at 16 x 32 (depth 8, widths 256 / 100 / 200).
  const std::vector<Shape> quick_shapes = {
      {"decoder Linear, 512 rows", 512, 280, 256},
      {"deconv0 chunk (800 cols from 256 ch)", 800, 256, 327},
      {"conv1 chunk (16 ch, K 128)", 16, 128, 2048},
      {"actor layer, 512 states", 512, 100, 100},
      {"value/reward layer, 7680 states", 7680, 140, 200},
      {"GRU gates, batch 512", 512, 120, 360},
  };
  const std::vector<Shape>& shapes = quick ? quick_shapes : paper;
  dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  dnnl::stream stream(engine);
  std::printf("# %d threads, median of %d; ratio = time / Eigen fp32 time\n", threads, repeats);
  std::printf("%-42s %8s %8s %8s %10s %10s %10s\n", "product (M x K x N)", "eigen", "dnnl32", "dnnlbf16", "dnnl32/e",
              "bf16/e", "sgemm/e");
  for (const Shape& s : shapes) {
    MatR a = MatR::Random(s.m, s.k), b = MatR::Random(s.k, s.n), c(s.m, s.n);
    const double eigen = median_ms(repeats, [&] { c.noalias() = a * b; });

    using tag = dnnl::memory::format_tag;
    using dt = dnnl::memory::data_type;
    auto run_dnnl = [&](dt type) {
      const dnnl::memory::desc ad({s.m, s.k}, type, tag::ab), bd({s.k, s.n}, type, tag::ab),
          cd({s.m, s.n}, dt::f32, tag::ab);
      dnnl::memory am(ad, engine), bm(bd, engine), cm(cd, engine, c.data());
      if (type == dt::f32) {
        std::memcpy(am.get_data_handle(), a.data(), sizeof(float) * s.m * s.k);
        std::memcpy(bm.get_data_handle(), b.data(), sizeof(float) * s.k * s.n);
      } else {  // fp32 -> bf16 once, outside the timing (weights would be kept in bf16)
        dnnl::memory a32({{s.m, s.k}, dt::f32, tag::ab}, engine, a.data()), b32({{s.k, s.n}, dt::f32, tag::ab}, engine, b.data());
        dnnl::reorder(a32, am).execute(stream, a32, am);
        dnnl::reorder(b32, bm).execute(stream, b32, bm);
        stream.wait();
      }
      const dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(ad, bd, cd), engine);
      dnnl::matmul mm(pd);
      return median_ms(repeats, [&] {
        mm.execute(stream, {{DNNL_ARG_SRC, am}, {DNNL_ARG_WEIGHTS, bm}, {DNNL_ARG_DST, cm}});
        stream.wait();
      });
    };
    const double d32 = run_dnnl(dt::f32), d16 = run_dnnl(dt::bf16);
    // oneDNN's BLAS-like row-major sgemm (no primitive to create): what lib/nn would call.
    const double sg = median_ms(repeats, [&] {
      dnnl_sgemm('N', 'N', s.m, s.n, s.k, 1.0f, a.data(), s.k, b.data(), s.n, 0.0f, c.data(), s.n);
    });
    char label[96];
    std::snprintf(label, sizeof label, "%s (%lldx%lldx%lld)", s.what, static_cast<long long>(s.m),
                  static_cast<long long>(s.k), static_cast<long long>(s.n));
    std::printf("%-42s %8.3f %8.3f %8.3f %10.3f %10.3f %10.3f\n", label, eigen, d32, d16, d32 / eigen, d16 / eigen,
                sg / eigen);
  }
  return 0;
}
