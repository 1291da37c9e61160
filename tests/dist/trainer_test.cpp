// A 2-process run (mpirun -np 2): the ranks end with the same parameters, and a run stopped and resumed
// equals an uninterrupted one byte for byte (checkpoint files and replay shards).
#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "dist/communicator.h"
#include "train/trainer.h"

namespace fs = std::filesystem;

namespace {

std::shared_ptr<dn::dist::Communicator> world() {
  static auto comm = dn::dist::connect(dn::dist::Launch::mpi);
  return comm;
}

dn::train::Config debug_config() {
  dn::train::Config c = dn::train::Config::preset("debug");
  c.set("train.batch_size=4");
  return c;
}

// A fresh directory every rank sees (the working directory is shared: one machine).
fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::current_path() / ("dist_trainer_test." + name);
  if (world()->rank() == 0) {
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  world()->barrier();
  return dir;
}

std::string bytes_of(const fs::path& p) {
  REQUIRE_MESSAGE(fs::exists(p), p.string());
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TEST_CASE("a 2-rank run keeps the same parameters on both ranks and logs from rank 0") {
  auto comm = world();
  REQUIRE(comm->size() == 2);
  const fs::path dir = fresh_dir("same");
  dn::train::Trainer t(debug_config(), dir.string(), 1, dn::dist::Launch::mpi);
  CHECK(t.processes() == 2);
  CHECK(t.run(4000, nullptr));
  CHECK(t.env_steps() == 4000);
  const uint64_t mine = t.parameter_hash();
  const auto all = comm->all_gather(&mine, sizeof(mine));
  CHECK(std::memcmp(all.data(), all.data() + sizeof(mine), sizeof(mine)) == 0);
  if (comm->rank() == 0) {
    CHECK(fs::exists(dir / "metrics.jsonl"));
    CHECK(fs::exists(dir / "ckpt" / "4000" / "state.json"));
    CHECK(bytes_of(dir / "ckpt" / "4000" / "state.json").find("\"processes\": 2") != std::string::npos);
    // Each rank's replay shard: 2 episodes of 1000 env steps per rank in 4000 global steps.
    CHECK(fs::exists(dir / "replay" / "episode-000001.safetensors"));
    CHECK(fs::exists(dir / "replay" / "rank-1" / "episode-000001.safetensors"));
    CHECK(!fs::exists(dir / "replay" / "episode-000002.safetensors"));
  }
  // The two collection envs are seeded per rank: their episodes differ.
  if (comm->rank() == 0)
    CHECK(bytes_of(dir / "replay" / "episode-000000.safetensors") != bytes_of(dir / "replay" / "rank-1" / "episode-000000.safetensors"));
}

TEST_CASE("a 2-rank run stopped and resumed equals an uninterrupted one, byte for byte") {
  auto comm = world();
  const fs::path a = fresh_dir("whole"), b = fresh_dir("resumed");
  {
    dn::train::Trainer t(debug_config(), a.string(), 1, dn::dist::Launch::mpi);
    CHECK(t.run(6000, nullptr));
  }
  {
    dn::train::Trainer t(debug_config(), b.string(), 1, dn::dist::Launch::mpi);
    CHECK(t.run(2000, nullptr));
  }
  {
    dn::train::Trainer t(debug_config(), b.string(), 1, dn::dist::Launch::mpi);
    CHECK(t.resumed());
    CHECK(t.env_steps() == 2000);
    CHECK(t.run(6000, nullptr));
  }
  comm->barrier();
  if (comm->rank() != 0) return;
  for (const char* f : {"model.safetensors", "optim.safetensors", "state.json"}) {
    CAPTURE(f);
    CHECK(bytes_of(a / "ckpt" / "6000" / f) == bytes_of(b / "ckpt" / "6000" / f));
  }
  for (const char* f : {"episode-000002.safetensors", "rank-1/episode-000002.safetensors"}) {
    CAPTURE(f);
    CHECK(bytes_of(a / "replay" / f) == bytes_of(b / "replay" / f));
  }
}

TEST_CASE("a 2-rank checkpoint is refused by another process count, and a batch must divide") {
  auto comm = world();
  const fs::path dir = fresh_dir("count");
  {
    dn::train::Trainer t(debug_config(), dir.string(), 1, dn::dist::Launch::mpi);
    CHECK(t.run(2000, nullptr));
  }
  comm->barrier();
  if (comm->rank() == 0) {
    // One process (no MPI) on the same directory.
    try {
      dn::train::Trainer t(debug_config(), dir.string(), 1, dn::dist::Launch::none);
      FAIL("a 2-process checkpoint was resumed by one process");
    } catch (const dn::Error& e) {
      CHECK(e.status() == DN_EINVAL);
      CHECK(std::string(e.what()).find("made by 2 processes") != std::string::npos);
      CHECK(std::string(e.what()).find("mpirun -np 2") != std::string::npos);
    }
  }
  dn::train::Config odd = debug_config();
  odd.set("train.batch_size=5");
  try {
    dn::train::Trainer t(odd, "", 1, dn::dist::Launch::mpi);
    FAIL("batch 5 split over 2 processes");
  } catch (const dn::Error& e) {
    CHECK(e.status() == DN_EINVAL);
    CHECK(std::string(e.what()).find("train.batch_size = 5 does not divide") != std::string::npos);
  }
}

TEST_CASE("parameters that differ between the ranks stop the run at the next test round") {
  auto comm = world();
  const fs::path dir = fresh_dir("differ");
  dn::train::Trainer t(debug_config(), dir.string(), 1, dn::dist::Launch::mpi);
  CHECK(t.run(2000, nullptr));
  if (comm->rank() == 1) {  // what a rank with another build or thread count would drift into
    auto& nets = const_cast<dn::train::Networks&>(t.networks());
    nets.policy->parameter_groups().front().second.front()->value.data()[0] += 1e-3f;
  }
  try {
    t.run(4000, nullptr);
    FAIL("the run went on with different parameters on the ranks");
  } catch (const dn::Error& e) {
    CHECK(e.status() == DN_ESTATE);
    CHECK(std::string(e.what()).find("the parameters of rank 1 differ from rank 0's") != std::string::npos);
  }
}
