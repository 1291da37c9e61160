// Data-parallel training over processes: the trainer talks to its peers only through a Communicator.
// One process needs no MPI at all (single_process()); under an MPI launcher (mpirun, srun) connect()
// joins MPI_COMM_WORLD (mpi_communicator.cpp, built where Open MPI is found). Every call is collective:
// all processes make the same calls in the same order, from the thread that connected.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "nn/adam.h"

namespace dn::dist {

// How a trainer finds its peers: none (one process), mpi (MPI_COMM_WORLD, even a singleton), or
// automatic: mpi when an MPI launcher started this process (launched_by_mpi), none otherwise.
enum class Launch { none, mpi, automatic };
// "none" (or null or ""), "mpi", "auto"; throws DN_EINVAL naming the value otherwise.
Launch parse_launch(const char* text);
// True when the environment shows an MPI launcher with more than one process or a rank (Open MPI's
// OMPI_COMM_WORLD_SIZE, PMIx's PMIX_RANK, PMI's PMI_SIZE): what mpirun and srun set.
bool launched_by_mpi();
// True when this build can use MPI.
bool mpi_available();

class Communicator {
 public:
  virtual ~Communicator() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  virtual const char* transport() const = 0;  // "none" or "mpi"

  // In-place sums and maxima over the processes: every process gets the same bits.
  virtual void sum(std::span<float> data) = 0;
  virtual void sum(std::span<double> data) = 0;
  virtual void max(std::span<int64_t> data) = 0;
  // Every process's `bytes` bytes, concatenated in rank order, on every process.
  virtual std::vector<uint8_t> all_gather(const void* data, size_t bytes) = 0;
  // Every process's bytes (any size) on rank 0, in rank order; the others get an empty list.
  virtual std::vector<std::vector<uint8_t>> gather(const std::vector<uint8_t>& data) = 0;
  virtual void barrier() = 0;
};

// This process failed in a multi-process section (an error may leave the others in a collective): skip
// MPI's orderly shutdown at exit, so the launcher ends the job when this process exits (with the error
// status the CLI returns) instead of every process waiting for the others. No effect without MPI.
void abandon_collectives();

// A process with no peers: rank 0 of 1, every collective the identity.
std::shared_ptr<Communicator> single_process();
// The communicator for `launch`. MPI is initialised once per process (unless the caller already did)
// and finalised at exit. Throws DN_EINVAL for mpi in a build without MPI, DN_EIO if MPI fails.
std::shared_ptr<Communicator> connect(Launch launch);

// Gradient averaging over a communicator: one fused buffer per call (every gradient of the optimiser's
// parameters, in order), summed, divided by the process count. With one process: nothing.
class AveragingSync final : public nn::GradientSync {
 public:
  explicit AveragingSync(std::shared_ptr<Communicator> comm) : comm_(std::move(comm)) {}
  void average(std::span<nn::Parameter* const> params) override;
  double seconds() const { return seconds_; }  // spent in average() (packing and the exchange)
  int64_t bytes() const { return bytes_; }     // exchanged, per process
  int64_t calls() const { return calls_; }     // exchanges (one per optimiser step)
  void reset_counters() { seconds_ = 0, bytes_ = 0, calls_ = 0; }

 private:
  std::shared_ptr<Communicator> comm_;
  std::vector<float> buffer_;
  double seconds_ = 0;
  int64_t bytes_ = 0, calls_ = 0;
};

// The ranks' rows of a batch of `rows` rows: rank r holds [begin, begin + count). Throws DN_EINVAL naming
// `key` when rows does not divide by the process count.
struct RowRange {
  int64_t begin = 0, count = 0;
};
RowRange rank_rows(int64_t rows, int rank, int size, const std::string& key);

}  // namespace dn::dist
