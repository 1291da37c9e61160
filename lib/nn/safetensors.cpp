#include "nn/safetensors.h"

#include <cerrno>
#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>

#include "core/error.h"
#include "core/file_io.h"

namespace dn::nn {

static_assert(std::endian::native == std::endian::little, "safetensors buffers are little-endian");

namespace {

[[noreturn]] void bad(const std::string& what) { fail(DN_EFORMAT, "safetensors: " + what); }

// ---- JSON writing ----
void append_json_string(std::string& out, std::string_view s) {
  out += '"';
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"') out += "\\\"";
    else if (c == '\\') out += "\\\\";
    else if (c == '\n') out += "\\n";
    else if (c == '\t') out += "\\t";
    else if (c == '\r') out += "\\r";
    else if (c < 0x20) {
      static const char* hex = "0123456789abcdef";
      out += "\\u00";
      out += hex[c >> 4];
      out += hex[c & 15];
    } else {
      out += ch;
    }
  }
  out += '"';
}

// ---- JSON reading: the subset a safetensors header uses (objects, strings, arrays of unsigned integers) ----
class JsonReader {
 public:
  explicit JsonReader(std::string_view s) : s_(s) {}

  void skip_ws() {
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r')) ++pos_;
  }
  bool at_end() const { return pos_ == s_.size(); }
  char peek() {
    skip_ws();
    if (pos_ >= s_.size()) bad("header JSON ends early");
    return s_[pos_];
  }
  void expect(char c) {
    if (peek() != c) bad(std::string("header JSON: expected '") + c + "' at byte " + std::to_string(pos_));
    ++pos_;
  }
  bool consume(char c) {
    if (peek() != c) return false;
    ++pos_;
    return true;
  }

  std::string string() {
    expect('"');
    std::string out;
    for (;;) {
      if (pos_ >= s_.size()) bad("header JSON: unterminated string");
      const auto c = static_cast<unsigned char>(s_[pos_++]);
      if (c == '"') return out;
      if (c < 0x20) bad("header JSON: control character in string");
      if (c != '\\') {
        out += static_cast<char>(c);
        continue;
      }
      if (pos_ >= s_.size()) bad("header JSON: unterminated escape");
      const char e = s_[pos_++];
      switch (e) {
        case '"': out += '"'; break;
        case '\\': out += '\\'; break;
        case '/': out += '/'; break;
        case 'b': out += '\b'; break;
        case 'f': out += '\f'; break;
        case 'n': out += '\n'; break;
        case 'r': out += '\r'; break;
        case 't': out += '\t'; break;
        case 'u': append_utf8(out, code_point()); break;
        default: bad(std::string("header JSON: bad escape \\") + e);
      }
    }
  }

  uint64_t unsigned_integer() {
    skip_ws();
    const size_t start = pos_;
    uint64_t v = 0;
    while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9') {
      const uint64_t digit = static_cast<uint64_t>(s_[pos_] - '0');
      if (v > (UINT64_MAX - digit) / 10) bad("header JSON: integer overflows 64 bits");
      v = v * 10 + digit;
      ++pos_;
    }
    if (pos_ == start) bad("header JSON: expected a non-negative integer at byte " + std::to_string(start));
    if (s_[start] == '0' && pos_ - start > 1) bad("header JSON: integer with a leading zero");
    if (pos_ < s_.size() && (s_[pos_] == '.' || s_[pos_] == 'e' || s_[pos_] == 'E'))
      bad("header JSON: expected an integer, found a fraction");
    return v;
  }

  std::vector<uint64_t> integer_array() {
    expect('[');
    std::vector<uint64_t> out;
    if (consume(']')) return out;
    do out.push_back(unsigned_integer());
    while (consume(','));
    expect(']');
    return out;
  }

 private:
  unsigned hex4() {
    if (pos_ + 4 > s_.size()) bad("header JSON: short \\u escape");
    unsigned v = 0;
    for (int i = 0; i < 4; ++i) {
      const char c = s_[pos_++];
      v <<= 4;
      if (c >= '0' && c <= '9') v |= static_cast<unsigned>(c - '0');
      else if (c >= 'a' && c <= 'f') v |= static_cast<unsigned>(c - 'a' + 10);
      else if (c >= 'A' && c <= 'F') v |= static_cast<unsigned>(c - 'A' + 10);
      else bad("header JSON: bad hex digit in \\u escape");
    }
    return v;
  }
  unsigned code_point() {
    const unsigned hi = hex4();
    if (hi >= 0xDC00 && hi <= 0xDFFF) bad("header JSON: lone low surrogate");
    if (hi < 0xD800 || hi > 0xDBFF) return hi;
    if (pos_ + 2 > s_.size() || s_[pos_] != '\\' || s_[pos_ + 1] != 'u') bad("header JSON: lone high surrogate");
    pos_ += 2;
    const unsigned lo = hex4();
    if (lo < 0xDC00 || lo > 0xDFFF) bad("header JSON: bad low surrogate");
    return 0x10000 + ((hi - 0xD800) << 10) + (lo - 0xDC00);
  }
  static void append_utf8(std::string& out, unsigned cp) {
    if (cp < 0x80) {
      out += static_cast<char>(cp);
    } else if (cp < 0x800) {
      out += static_cast<char>(0xC0 | (cp >> 6));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
      out += static_cast<char>(0xE0 | (cp >> 12));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else {
      out += static_cast<char>(0xF0 | (cp >> 18));
      out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    }
  }

  std::string_view s_;
  size_t pos_ = 0;
};

// Strict UTF-8 (no overlongs, no surrogates, at most U+10FFFF), as a Rust &str requires.
bool valid_utf8(std::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    int extra;
    unsigned cp;
    if (c < 0x80) { ++i; continue; }
    if ((c & 0xE0) == 0xC0) { extra = 1; cp = c & 0x1F; }
    else if ((c & 0xF0) == 0xE0) { extra = 2; cp = c & 0x0F; }
    else if ((c & 0xF8) == 0xF0) { extra = 3; cp = c & 0x07; }
    else return false;
    if (i + extra >= s.size()) return false;
    for (int k = 1; k <= extra; ++k) {
      const auto d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (d & 0x3F);
    }
    static const unsigned min_for[4] = {0, 0x80, 0x800, 0x10000};
    if (cp < min_for[extra] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += extra + 1;
  }
  return true;
}

bool known_dtype(const std::string& d) {
  static const std::set<std::string> names = {"BOOL", "U8",  "I8",  "I16",     "U16",     "F16",    "BF16",
                                              "I32",  "U32", "F32", "F64",     "I64",     "U64",    "F8_E4M3",
                                              "F8_E5M2", "F8_E8M0", "F6_E2M3", "F6_E3M2", "F4"};
  return names.count(d) > 0;
}

struct Entry {
  std::string name;
  Shape shape;
  uint64_t begin = 0, end = 0;
  bool bytes = false;  // U8 rather than F32
};

Entry parse_entry(JsonReader& r, const std::string& name, uint64_t buffer_size) {
  Entry e;
  e.name = name;
  bool has_dtype = false, has_shape = false, has_offsets = false;
  std::string dtype;
  std::vector<uint64_t> shape, offsets;
  r.expect('{');
  if (!r.consume('}')) {
    do {
      const std::string key = r.string();
      r.expect(':');
      bool* seen = nullptr;
      if (key == "dtype") { dtype = r.string(); seen = &has_dtype; }
      else if (key == "shape") { shape = r.integer_array(); seen = &has_shape; }
      else if (key == "data_offsets") { offsets = r.integer_array(); seen = &has_offsets; }
      else bad("tensor \"" + name + "\" has unknown field \"" + key + "\"");
      if (*seen) bad("tensor \"" + name + "\" repeats field \"" + key + "\"");
      *seen = true;
    } while (r.consume(','));
    r.expect('}');
  }
  if (!has_dtype || !has_shape || !has_offsets) bad("tensor \"" + name + "\" lacks dtype, shape or data_offsets");
  if (!known_dtype(dtype)) bad("tensor \"" + name + "\" has unknown dtype \"" + dtype + "\"");
  if (dtype != "F32" && dtype != "U8") bad("tensor \"" + name + "\" has dtype " + dtype + "; only F32 and U8 are supported");
  e.bytes = dtype == "U8";
  if (shape.size() > static_cast<size_t>(kMaxRank))
    bad("tensor \"" + name + "\" has rank " + std::to_string(shape.size()) + " (at most 5 supported)");
  if (offsets.size() != 2) bad("tensor \"" + name + "\" data_offsets must be [begin, end]");
  e.begin = offsets[0];
  e.end = offsets[1];
  if (e.end < e.begin) bad("tensor \"" + name + "\" data_offsets end before they begin");
  if (e.end > buffer_size)
    bad("truncated: tensor \"" + name + "\" ends at byte " + std::to_string(e.end) + " of a " +
        std::to_string(buffer_size) + "-byte buffer");
  // The byte count is compared with the span after each factor, so the product never overflows.
  const uint64_t span = e.end - e.begin;
  uint64_t bytes = e.bytes ? 1 : 4;
  std::array<int64_t, kMaxRank> dims{};
  for (size_t i = 0; i < shape.size(); ++i) {
    if (shape[i] > static_cast<uint64_t>(INT64_MAX)) bad("tensor \"" + name + "\" has a dimension over 2^63");
    if (shape[i] != 0 && bytes > span / shape[i] && bytes != 0)
      bad("tensor \"" + name + "\" shape needs more than the " + std::to_string(span) + " bytes its offsets span");
    bytes *= shape[i];
    dims[i] = static_cast<int64_t>(shape[i]);
  }
  e.shape = Shape::of(std::span<const int64_t>(dims.data(), shape.size()));
  if (bytes != span)
    bad("tensor \"" + name + "\" of shape " + e.shape.str() + " needs " + std::to_string(bytes) + " bytes, offsets span " +
        std::to_string(span));
  return e;
}

}  // namespace

std::string encode_safetensors(const TensorRefs& tensors, const Metadata& metadata, const ByteTensorRefs& byte_tensors) {
  // One sorted list over both kinds: name, dtype, shape, data, byte count.
  struct Item {
    std::string name;
    const char* dtype;
    const Shape* shape;
    const char* data;
    uint64_t bytes;
  };
  std::vector<Item> sorted;
  for (const auto& [name, t] : tensors)
    sorted.push_back({name, "F32", &t->shape(), reinterpret_cast<const char*>(t->data()), static_cast<uint64_t>(t->numel()) * 4});
  for (const auto& [name, t] : byte_tensors) {
    if (static_cast<int64_t>(t->data.size()) != t->shape.numel())
      fail(DN_EINVAL, "safetensors: byte tensor \"" + name + "\" holds " + std::to_string(t->data.size()) +
                          " bytes for shape " + t->shape.str());
    sorted.push_back({name, "U8", &t->shape, reinterpret_cast<const char*>(t->data.data()), t->data.size()});
  }
  std::sort(sorted.begin(), sorted.end(), [](const Item& a, const Item& b) { return a.name < b.name; });
  for (size_t i = 0; i < sorted.size(); ++i) {
    if (sorted[i].name.empty() || sorted[i].name == "__metadata__" || !valid_utf8(sorted[i].name))
      fail(DN_EINVAL, "safetensors: invalid tensor name \"" + sorted[i].name + "\"");
    if (i > 0 && sorted[i].name == sorted[i - 1].name)
      fail(DN_EINVAL, "safetensors: duplicate tensor name \"" + sorted[i].name + "\"");
  }
  std::string header = "{";
  if (!metadata.empty()) {
    header += "\"__metadata__\":{";
    bool first = true;
    for (const auto& [k, v] : metadata) {
      if (!valid_utf8(k) || !valid_utf8(v)) fail(DN_EINVAL, "safetensors: metadata \"" + k + "\" is not valid UTF-8");
      if (!first) header += ',';
      first = false;
      append_json_string(header, k);
      header += ':';
      append_json_string(header, v);
    }
    header += '}';
  }
  uint64_t offset = 0;
  for (const Item& item : sorted) {
    if (header.size() > 1) header += ',';
    append_json_string(header, item.name);
    header += ":{\"dtype\":\"" + std::string(item.dtype) + "\",\"shape\":[";
    for (int i = 0; i < item.shape->rank(); ++i) {
      if (i) header += ',';
      header += std::to_string((*item.shape)[i]);
    }
    header += "],\"data_offsets\":[" + std::to_string(offset) + "," + std::to_string(offset + item.bytes) + "]}";
    offset += item.bytes;
  }
  header += '}';
  header.append((8 - header.size() % 8) % 8, ' ');
  std::string out(8, '\0');
  const uint64_t n = header.size();
  std::memcpy(out.data(), &n, 8);
  out += header;
  out.reserve(out.size() + offset);
  for (const Item& item : sorted) out.append(item.data, static_cast<size_t>(item.bytes));
  return out;
}

SafetensorsContent decode_safetensors(std::string_view bytes) {
  if (bytes.size() < 8) bad("truncated: " + std::to_string(bytes.size()) + " bytes, fewer than the 8-byte header size");
  uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  if (n > kSafetensorsMaxHeader) bad("header size " + std::to_string(n) + " exceeds the 100000000-byte limit");
  if (n > bytes.size() - 8)
    bad("truncated: header of " + std::to_string(n) + " bytes, file has " + std::to_string(bytes.size() - 8) + " after the size");
  const std::string_view header = bytes.substr(8, n);
  if (header.empty() || header[0] != '{') bad("header does not begin with '{'");
  if (!valid_utf8(header)) bad("header is not valid UTF-8");
  const std::string_view buffer = bytes.substr(8 + n);

  SafetensorsContent out;
  std::vector<Entry> entries;
  std::set<std::string> names;
  JsonReader r(header);
  r.expect('{');
  if (!r.consume('}')) {
    do {
      const std::string name = r.string();
      r.expect(':');
      if (!names.insert(name).second) bad("duplicate key \"" + name + "\"");
      if (name == "__metadata__") {
        r.expect('{');
        if (!r.consume('}')) {
          do {
            const std::string key = r.string();
            r.expect(':');
            if (r.peek() != '"') bad("__metadata__ value of \"" + key + "\" is not a string");
            if (!out.metadata.emplace(key, r.string()).second) bad("duplicate __metadata__ key \"" + key + "\"");
          } while (r.consume(','));
          r.expect('}');
        }
      } else {
        entries.push_back(parse_entry(r, name, buffer.size()));
      }
    } while (r.consume(','));
    r.expect('}');
  }
  r.skip_ws();
  if (!r.at_end()) bad("header has bytes after the JSON object");

  // The buffer must be covered exactly: no overlaps, no holes, nothing after the last tensor.
  std::vector<const Entry*> order;
  for (const Entry& e : entries) order.push_back(&e);
  std::stable_sort(order.begin(), order.end(), [](const Entry* a, const Entry* b) {
    return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
  });
  uint64_t expected = 0;
  for (const Entry* e : order) {
    if (e->begin < expected) bad("tensor \"" + e->name + "\" overlaps the previous tensor's bytes");
    if (e->begin > expected) bad("hole in the buffer before tensor \"" + e->name + "\"");
    expected = e->end;
  }
  if (expected != buffer.size())
    bad("buffer has " + std::to_string(buffer.size()) + " bytes, tensors index " + std::to_string(expected));

  for (const Entry& e : entries) {
    if (e.bytes) {
      ByteTensor t{e.shape, std::vector<uint8_t>(buffer.begin() + static_cast<std::ptrdiff_t>(e.begin),
                                                 buffer.begin() + static_cast<std::ptrdiff_t>(e.end))};
      out.byte_tensors.emplace(e.name, std::move(t));
      continue;
    }
    Tensor t(e.shape);
    // A tensor with a zero dimension has no storage (data() may be null, which memcpy may not take).
    if (e.end > e.begin) std::memcpy(t.data(), buffer.data() + e.begin, static_cast<size_t>(e.end - e.begin));
    out.tensors.emplace(e.name, std::move(t));
  }
  return out;
}

void save_safetensors(const std::string& path, const TensorRefs& tensors, const Metadata& metadata) {
  write_file(path, encode_safetensors(tensors, metadata));
}

SafetensorsContent load_safetensors(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) fail(DN_ENOTFOUND, "no such file: " + path);
  std::ifstream f(path, std::ios::binary);
  if (!f) fail(DN_EIO, "cannot open " + path);
  std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) fail(DN_EIO, "reading " + path + " failed");
  try {
    return decode_safetensors(bytes);
  } catch (const Error& e) {
    fail(e.status(), std::string(e.what()) + " (" + path + ")");
  }
}

TensorRefs parameter_tensors(std::span<Parameter* const> params) {
  TensorRefs out;
  for (const Parameter* p : params) out.emplace_back(p->name, &p->value);
  return out;
}

void load_parameters(const SafetensorsContent& content, std::span<Parameter* const> params) {
  std::vector<const Tensor*> sources;
  for (const Parameter* p : params) {
    const auto it = content.tensors.find(p->name);
    if (it == content.tensors.end()) fail(DN_EFORMAT, "checkpoint lacks parameter " + p->name);
    if (!(it->second.shape() == p->value.shape()))
      fail(DN_EFORMAT, "checkpoint parameter " + p->name + " has shape " + it->second.shape().str() + ", expected " +
                           p->value.shape().str());
    sources.push_back(&it->second);
  }
  // Copy in place: the storage (and any pointer a tape holds to it) stays the same.
  for (size_t i = 0; i < params.size(); ++i)
    std::copy(sources[i]->span().begin(), sources[i]->span().end(), params[i]->value.span().begin());
}

}  // namespace dn::nn
