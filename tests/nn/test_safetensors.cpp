// safetensors: golden bytes (checked against Python's json + struct reading, see the report), round
// trips, and rejection of every kind of corrupt file with DN_EFORMAT and no crash.
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "gradcheck.h"
#include "nn/adam.h"
#include "nn/modules.h"
#include "nn/safetensors.h"

using namespace dn;
using namespace dn::nn;

namespace {

std::string le64(uint64_t n) {
  std::string s(8, '\0');
  std::memcpy(s.data(), &n, 8);
  return s;
}

// A file from a header (padded to 8 bytes as our writer does) and `buffer_bytes` bytes of data.
std::string file_with(const std::string& header, size_t buffer_bytes) {
  std::string h = header;
  h.append((8 - h.size() % 8) % 8, ' ');
  return le64(h.size()) + h + std::string(buffer_bytes, '\x11');
}

dn_status status_of(std::string_view bytes) {
  try {
    decode_safetensors(bytes);
  } catch (const Error& e) {
    return e.status();
  }
  return DN_OK;
}

std::string message_of(std::string_view bytes) {
  try {
    decode_safetensors(bytes);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

const char* kGoldenHeader =
    R"({"__metadata__":{"format":"dmdp-ckpt","note":"a \"quoted\"\nline"},)"
    R"("a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b.c":{"dtype":"F32","shape":[],"data_offsets":[8,12]}} )";

std::string golden_bytes() {
  const unsigned char data[12] = {0, 0, 0x80, 0x3f, 0, 0, 0, 0xc0, 0, 0, 0, 0x3f};  // 1, -2, 0.5
  return le64(176) + kGoldenHeader + std::string(reinterpret_cast<const char*>(data), 12);
}

}  // namespace

TEST_CASE("safetensors writer produces the golden bytes") {
  const Tensor a(Shape{2}, {1.0f, -2.0f});
  const Tensor bc(Shape{}, {0.5f});
  const Metadata meta{{"format", "dmdp-ckpt"}, {"note", "a \"quoted\"\nline"}};
  const std::string bytes = encode_safetensors({{"b.c", &bc}, {"a", &a}}, meta);
  CHECK(std::strlen(kGoldenHeader) == 176);
  CHECK(bytes == golden_bytes());
  CHECK((bytes.size() - 12) % 8 == 0);
  CHECK_THROWS_AS(encode_safetensors({{"a", &a}, {"a", &bc}}), dn::Error);
  CHECK_THROWS_AS(encode_safetensors({{"bad\xff", &a}}), dn::Error);
  CHECK_THROWS_AS(encode_safetensors({{"a", &a}}, {{"k", "\xc3"}}), dn::Error);
}

TEST_CASE("safetensors round trip of tensors and metadata") {
  const auto content = decode_safetensors(golden_bytes());
  CHECK(content.metadata.at("note") == "a \"quoted\"\nline");
  CHECK(content.tensors.at("a").shape() == Shape{2});
  CHECK(content.tensors.at("a")[1] == -2.0f);
  CHECK(content.tensors.at("b.c").shape() == Shape{});
  CHECK(content.tensors.at("b.c")[0] == 0.5f);

  // Unicode escapes, empty tensors and a file on disk.
  const std::string header =
      R"({"__metadata__":{"k\u00e9\ud83d\ude00":"v"},"empty":{"dtype":"F32","shape":[0,3],"data_offsets":[0,0]},)"
      R"("x":{"dtype":"F32","shape":[1,1],"data_offsets":[0,4]}})";
  const auto c2 = decode_safetensors(file_with(header, 4));
  CHECK(c2.metadata.count("k\xc3\xa9\xf0\x9f\x98\x80") == 1);
  CHECK(c2.tensors.at("empty").numel() == 0);

  Rng rng(3);
  const MLP mlp(3, {4}, 2, rng);
  const auto path = (std::filesystem::temp_directory_path() / "dn_nn_test_model.safetensors").string();
  save_safetensors(path, parameter_tensors(mlp.parameters()), {{"step", "7"}});
  const MLP other(3, {4}, 2, rng);
  const auto loaded = load_safetensors(path);
  CHECK(loaded.metadata.at("step") == "7");
  const float* storage = other.parameters()[0]->value.data();
  load_parameters(loaded, other.parameters());
  CHECK(other.parameters()[0]->value.data() == storage);  // copied in place
  for (size_t i = 0; i < mlp.parameters().size(); ++i)
    CHECK(std::memcmp(mlp.parameters()[i]->value.data(), other.parameters()[i]->value.data(),
                      mlp.parameters()[i]->value.numel() * 4) == 0);
  std::filesystem::remove(path);
  try {
    load_safetensors(path);
    FAIL("loading a missing file must throw");
  } catch (const Error& e) {
    CHECK(e.status() == DN_ENOTFOUND);
  }
}

TEST_CASE("safetensors rejects corrupt files with DN_EFORMAT") {
  const std::string ok = R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  REQUIRE(status_of(file_with(ok, 8)) == DN_OK);

  SUBCASE("truncated") {
    CHECK(status_of("") == DN_EFORMAT);
    CHECK(status_of(std::string("\x08\x00\x00", 3)) == DN_EFORMAT);
    const std::string full = file_with(ok, 8);
    CHECK(message_of(full.substr(0, full.size() - 1)).find("truncated") != std::string::npos);
    CHECK(message_of(full.substr(0, 20)).find("truncated") != std::string::npos);  // inside the header
  }
  SUBCASE("header over 100 MB") {
    CHECK(message_of(le64(100'000'001) + "{}").find("100000000") != std::string::npos);
    CHECK(status_of(le64(UINT64_MAX) + "{}") == DN_EFORMAT);
  }
  SUBCASE("bad offsets") {
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[8,0]}})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,12]}})", 12)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0]}})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,99999999999999999999]}})", 8)) ==
          DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[-1,7]}})", 8)) == DN_EFORMAT);
  }
  SUBCASE("overlapping ranges, holes and unindexed bytes") {
    const std::string two = R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],)";
    CHECK(message_of(file_with(two + R"("data_offsets":[4,12]}})", 12)).find("overlaps") != std::string::npos);
    CHECK(message_of(file_with(two + R"("data_offsets":[12,20]}})", 20)).find("hole") != std::string::npos);
    CHECK(status_of(file_with(two + R"("data_offsets":[0,8]}})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(ok, 12)) == DN_EFORMAT);  // 4 bytes nobody indexes
  }
  SUBCASE("wrong dtype") {
    CHECK(message_of(file_with(R"({"a":{"dtype":"F16","shape":[2],"data_offsets":[0,4]}})", 4)).find("only F32") !=
          std::string::npos);
    CHECK(message_of(file_with(R"({"a":{"dtype":"Q4","shape":[2],"data_offsets":[0,8]}})", 8)).find("unknown dtype") !=
          std::string::npos);
  }
  SUBCASE("wrong shape") {
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[1,1,1,1,1,2],"data_offsets":[0,8]}})", 8)) ==
          DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[4294967296,4294967296],"data_offsets":[0,8]}})", 8)) ==
          DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[0,18446744073709551615],"data_offsets":[0,0]}})", 0)) ==
          DN_EFORMAT);
    // A well-formed file whose tensor does not fit the parameter.
    Rng rng(1);
    const Linear layer(2, 1, rng);  // weight [1, 2], bias [1]
    const Tensor w(Shape{2, 1}), b(Shape{1});
    const auto content = decode_safetensors(encode_safetensors({{"weight", &w}, {"bias", &b}}));
    const float before = layer.weight.value[0];
    try {
      load_parameters(content, layer.parameters());
      FAIL("a shape mismatch must throw");
    } catch (const Error& e) {
      CHECK(e.status() == DN_EFORMAT);
      CHECK(std::string(e.what()).find("weight") != std::string::npos);
    }
    CHECK(layer.weight.value[0] == before);  // nothing changed
    const auto missing = decode_safetensors(encode_safetensors({{"weight", &w}}));
    CHECK_THROWS_AS(load_parameters(missing, layer.parameters()), dn::Error);
  }
  SUBCASE("malformed header JSON") {
    CHECK(status_of(file_with(R"( {"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}}x)", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2.0],"data_offsets":[0,8]}})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2]}})", 0)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8],"x":1}})", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"__metadata__":{"k":1},"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 8)) ==
          DN_EFORMAT);
    CHECK(message_of(file_with(ok.substr(0, ok.size() - 1) + R"(,"a":{"dtype":"F32","shape":[0],"data_offsets":[8,8]}})", 8))
              .find("duplicate") != std::string::npos);
    CHECK(status_of(file_with("{\"\xff\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]}}", 8)) == DN_EFORMAT);
    CHECK(status_of(file_with(R"({"\ud800":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 8)) == DN_EFORMAT);
  }
}

TEST_CASE("no truncation or byte flip of a valid file crashes the reader") {
  const std::string good = golden_bytes();
  int rejected = 0;
  for (size_t len = 0; len < good.size(); ++len) rejected += status_of(good.substr(0, len)) == DN_EFORMAT;
  CHECK(rejected == static_cast<int>(good.size()));
  for (size_t i = 0; i < good.size(); ++i)
    for (const unsigned char flip : {0x01, 0x80, 0xff}) {
      std::string bad = good;
      bad[i] = static_cast<char>(bad[i] ^ flip);
      const dn_status s = status_of(bad);
      CHECK((s == DN_OK || s == DN_EFORMAT));
    }
}

TEST_CASE("optimiser state through safetensors") {
  Parameter w{"layer.weight", Tensor(Shape{2}, {1.0f, 2.0f}), Tensor(Shape{2}, {0.1f, -0.2f})};
  Adam adam({&w}, AdamOptions{.lr = 0.01});
  adam.step();
  TensorRefs tensors;
  Metadata meta;
  adam.export_state("actor.", tensors, meta);
  const auto content = decode_safetensors(encode_safetensors(tensors, meta));
  Parameter w2{"layer.weight", w.value, Tensor(Shape{2}, {0.1f, -0.2f})};
  Adam restored({&w2}, AdamOptions{.lr = 0.01});
  restored.import_state("actor.", content.tensors, content.metadata);
  CHECK(restored.steps() == 1);
  adam.step();
  restored.step();
  CHECK(std::memcmp(w.value.data(), w2.value.data(), 8) == 0);
}
