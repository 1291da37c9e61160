#include "dist/communicator.h"

#include <chrono>
#include <cstdlib>
#include <cstring>

#include "core/error.h"

namespace dn::dist {

#ifdef DENOISE_HAVE_MPI
std::shared_ptr<Communicator> connect_mpi();  // mpi_communicator.cpp
void abandon_mpi();
bool mpi_available() { return true; }
void abandon_collectives() { abandon_mpi(); }
#else
bool mpi_available() { return false; }
void abandon_collectives() {}
#endif

Launch parse_launch(const char* text) {
  const std::string s = text ? text : "";
  if (s.empty() || s == "none") return Launch::none;
  if (s == "mpi") return Launch::mpi;
  if (s == "auto") return Launch::automatic;
  fail(DN_EINVAL, "distributed must be \"none\", \"mpi\" or \"auto\", not \"" + s + "\"");
}

bool launched_by_mpi() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE", "PMI_RANK"})
    if (const char* v = std::getenv(name); v && *v) return true;
  return false;
}

namespace {

class SingleProcess final : public Communicator {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  const char* transport() const override { return "none"; }
  void sum(std::span<float>) override {}
  void sum(std::span<double>) override {}
  void max(std::span<int64_t>) override {}
  std::vector<uint8_t> all_gather(const void* data, size_t bytes) override {
    const auto* p = static_cast<const uint8_t*>(data);
    return std::vector<uint8_t>(p, p + bytes);
  }
  std::vector<std::vector<uint8_t>> gather(const std::vector<uint8_t>& data) override { return {data}; }
  void barrier() override {}
};

}  // namespace

std::shared_ptr<Communicator> single_process() { return std::make_shared<SingleProcess>(); }

std::shared_ptr<Communicator> connect(Launch launch) {
  if (launch == Launch::automatic) launch = launched_by_mpi() ? Launch::mpi : Launch::none;
  if (launch == Launch::none) return single_process();
#ifdef DENOISE_HAVE_MPI
  return connect_mpi();
#else
  fail(DN_EINVAL, "distributed = \"mpi\": this build of denoise has no MPI (install libopenmpi-dev and rebuild with DENOISE_MPI=ON)");
#endif
}

void AveragingSync::average(std::span<nn::Parameter* const> params) {
  if (comm_->size() == 1) return;
  const auto start = std::chrono::steady_clock::now();
  size_t total = 0;
  for (const nn::Parameter* p : params) total += static_cast<size_t>(p->grad.numel());
  buffer_.resize(total);
  float* at = buffer_.data();
  for (const nn::Parameter* p : params) {
    std::memcpy(at, p->grad.data(), static_cast<size_t>(p->grad.numel()) * sizeof(float));
    at += p->grad.numel();
  }
  comm_->sum(buffer_);
  // Every process divides the same sums by the same count: the same bits everywhere.
  const float scale = 1.0f / static_cast<float>(comm_->size());
  at = buffer_.data();
  for (nn::Parameter* p : params) {
    float* g = p->grad.data();
    for (int64_t i = 0; i < p->grad.numel(); ++i) g[i] = at[i] * scale;
    at += p->grad.numel();
  }
  bytes_ += static_cast<int64_t>(total * sizeof(float));
  ++calls_;
  seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

RowRange rank_rows(int64_t rows, int rank, int size, const std::string& key) {
  if (rows % size != 0)
    fail(DN_EINVAL, key + " = " + std::to_string(rows) + " does not divide by the " + std::to_string(size) +
                        " processes of this run: each process trains on " + key + " / processes rows");
  const int64_t count = rows / size;
  return {count * rank, count};
}

}  // namespace dn::dist
