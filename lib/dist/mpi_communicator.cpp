// The MPI transport of lib/dist (Open MPI; any MPI-3 library): a duplicate of MPI_COMM_WORLD with
// errors returned (not fatal), so an MPI failure becomes a DN_EIO exception the C ABI reports.
#include <mpi.h>

#include <cstdlib>
#include <cstring>
#include <limits>
#include <mutex>
#include <string>

#include "core/error.h"
#include "dist/communicator.h"

namespace dn::dist {
namespace {

bool g_we_initialised = false;
bool g_failed = false;

void finalize_at_exit() {
  // After a failure the other processes may sit in a collective: an orderly MPI_Finalize would wait for
  // them, so it is skipped and the launcher ends the job when this process exits.
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (g_we_initialised && !g_failed && !finalized) MPI_Finalize();
}

void check(int code, const char* what) {
  if (code == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int length = 0;
  MPI_Error_string(code, text, &length);
  g_failed = true;
  fail(DN_EIO, std::string("MPI ") + what + " failed: " + std::string(text, static_cast<size_t>(length)));
}

class MpiCommunicator final : public Communicator {
 public:
  MpiCommunicator() {
    check(MPI_Comm_dup(MPI_COMM_WORLD, &comm_), "Comm_dup");
    check(MPI_Comm_set_errhandler(comm_, MPI_ERRORS_RETURN), "Comm_set_errhandler");
    check(MPI_Comm_rank(comm_, &rank_), "Comm_rank");
    check(MPI_Comm_size(comm_, &size_), "Comm_size");
  }
  ~MpiCommunicator() override {
    int finalized = 0;
    MPI_Finalized(&finalized);
    if (!finalized && !g_failed) MPI_Comm_free(&comm_);
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  const char* transport() const override { return "mpi"; }

  void sum(std::span<float> data) override { reduce(data.data(), data.size(), MPI_FLOAT, MPI_SUM, "Allreduce"); }
  void sum(std::span<double> data) override { reduce(data.data(), data.size(), MPI_DOUBLE, MPI_SUM, "Allreduce"); }
  void max(std::span<int64_t> data) override { reduce(data.data(), data.size(), MPI_INT64_T, MPI_MAX, "Allreduce"); }

  std::vector<uint8_t> all_gather(const void* data, size_t bytes) override {
    std::vector<uint8_t> out(bytes * static_cast<size_t>(size_));
    check(MPI_Allgather(data, count_of(bytes), MPI_BYTE, out.data(), count_of(bytes), MPI_BYTE, comm_), "Allgather");
    return out;
  }

  std::vector<std::vector<uint8_t>> gather(const std::vector<uint8_t>& data) override {
    const int64_t mine = static_cast<int64_t>(data.size());
    const std::vector<uint8_t> sizes_raw = all_gather(&mine, sizeof(mine));
    std::vector<int> counts(static_cast<size_t>(size_)), offsets(static_cast<size_t>(size_));
    int64_t total = 0;
    for (int r = 0; r < size_; ++r) {
      int64_t n = 0;
      std::memcpy(&n, sizes_raw.data() + static_cast<size_t>(r) * sizeof(n), sizeof(n));
      counts[static_cast<size_t>(r)] = count_of(static_cast<size_t>(n));
      offsets[static_cast<size_t>(r)] = count_of(static_cast<size_t>(total));
      total += n;
    }
    std::vector<uint8_t> all(rank_ == 0 ? static_cast<size_t>(total) : 0);
    check(MPI_Gatherv(data.data(), count_of(data.size()), MPI_BYTE, all.data(), counts.data(), offsets.data(), MPI_BYTE, 0, comm_),
          "Gatherv");
    std::vector<std::vector<uint8_t>> out;
    if (rank_ != 0) return out;
    for (int r = 0; r < size_; ++r) {
      const auto* p = all.data() + offsets[static_cast<size_t>(r)];
      out.emplace_back(p, p + counts[static_cast<size_t>(r)]);
    }
    return out;
  }

  void barrier() override { check(MPI_Barrier(comm_), "Barrier"); }

 private:
  void reduce(void* data, size_t n, MPI_Datatype type, MPI_Op op, const char* what) {
    if (size_ == 1 || n == 0) return;
    check(MPI_Allreduce(MPI_IN_PLACE, data, count_of(n), type, op, comm_), what);
  }
  static int count_of(size_t n) {
    if (n > static_cast<size_t>(std::numeric_limits<int>::max()))
      fail(DN_EINVAL, "an MPI message of " + std::to_string(n) + " elements exceeds MPI's int count");
    return static_cast<int>(n);
  }
  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0, size_ = 1;
};

}  // namespace

void abandon_mpi() { g_failed = true; }

std::shared_ptr<Communicator> connect_mpi() {
  static std::once_flag once;
  std::call_once(once, [] {
    int initialized = 0;
    MPI_Initialized(&initialized);
    if (initialized) return;  // the caller runs MPI itself (and finalises it)
    int provided = 0;
    // Only the connecting thread calls MPI; the GEMM threads never do.
    if (MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS)
      fail(DN_EIO, "MPI_Init_thread failed");
    g_we_initialised = true;
    std::atexit(finalize_at_exit);
  });
  return std::make_shared<MpiCommunicator>();
}

}  // namespace dn::dist
