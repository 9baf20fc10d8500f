#include "tests/frontend/npz.h"

#include <zlib.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

namespace fathom {
namespace {

uint32_t Le32(const std::string& b, size_t at) {
  return static_cast<uint32_t>(static_cast<uint8_t>(b[at])) |
         static_cast<uint32_t>(static_cast<uint8_t>(b[at + 1])) << 8 |
         static_cast<uint32_t>(static_cast<uint8_t>(b[at + 2])) << 16 |
         static_cast<uint32_t>(static_cast<uint8_t>(b[at + 3])) << 24;
}
uint16_t Le16(const std::string& b, size_t at) {
  return static_cast<uint16_t>(static_cast<uint8_t>(b[at]) | static_cast<uint8_t>(b[at + 1]) << 8);
}

bool Fail(std::string* error, const std::string& message) {
  if (error != nullptr) *error = message;
  return false;
}

}  // namespace

bool ParseNpy(const std::string& bytes, const std::string& source, NpyArray* array,
              std::string* error) {
  if (bytes.size() < 10 || bytes.compare(0, 6, "\x93NUMPY") != 0) {
    return Fail(error, source + ": not a .npy array (no \\x93NUMPY magic)");
  }
  const int major = static_cast<uint8_t>(bytes[6]);
  size_t header_len = 0, header_at = 0;
  if (major == 1) {
    header_len = Le16(bytes, 8);
    header_at = 10;
  } else if (bytes.size() >= 12) {
    header_len = Le32(bytes, 8);
    header_at = 12;
  }
  if (header_at == 0 || header_at + header_len > bytes.size()) {
    return Fail(error, source + ": truncated .npy header");
  }
  const std::string header = bytes.substr(header_at, header_len);
  const bool f4 = header.find("'<f4'") != std::string::npos;
  const bool f8 = header.find("'<f8'") != std::string::npos;
  if (!f4 && !f8) return Fail(error, source + ": expected dtype <f4 or <f8 in " + header);
  if (header.find("'fortran_order': False") == std::string::npos) {
    return Fail(error, source + ": expected a C-order array");
  }
  const size_t open = header.find('(', header.find("'shape'"));
  const size_t close = header.find(')', open);
  if (open == std::string::npos || close == std::string::npos) {
    return Fail(error, source + ": no shape in the .npy header");
  }
  array->shape.clear();
  std::stringstream shape(header.substr(open + 1, close - open - 1));
  std::string item;
  size_t count = 1;
  while (std::getline(shape, item, ',')) {
    if (item.find_first_not_of(' ') == std::string::npos) continue;
    array->shape.push_back(std::stoi(item));
    count *= static_cast<size_t>(array->shape.back());
  }
  const size_t data_at = header_at + header_len;
  const size_t element = f4 ? 4 : 8;
  if (bytes.size() - data_at < count * element) {
    return Fail(error, source + ": the data is shorter than the shape says");
  }
  array->data.resize(count);
  for (size_t i = 0; i < count; ++i) {
    if (f4) {
      std::memcpy(&array->data[i], bytes.data() + data_at + 4 * i, 4);
    } else {
      double v;
      std::memcpy(&v, bytes.data() + data_at + 8 * i, 8);
      array->data[i] = static_cast<float>(v);
    }
  }
  return true;
}

bool ReadNpz(const std::string& path, const std::string& name, NpyArray* array,
             std::string* error) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return Fail(error, path + ": cannot open");
  const std::string zip((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  // End of central directory record, searched from the end (it may carry a comment).
  size_t eocd = std::string::npos;
  for (size_t at = zip.size() >= 22 ? zip.size() - 22 : 0; at + 22 <= zip.size(); --at) {
    if (Le32(zip, at) == 0x06054b50) {
      eocd = at;
      break;
    }
    if (at == 0) break;
  }
  if (eocd == std::string::npos) return Fail(error, path + ": not a zip archive (.npz)");
  const int entries = Le16(zip, eocd + 10);
  size_t at = Le32(zip, eocd + 16);
  const std::string wanted = name + ".npy";
  for (int e = 0; e < entries; ++e) {
    if (at + 46 > zip.size() || Le32(zip, at) != 0x02014b50) {
      return Fail(error, path + ": corrupt zip central directory");
    }
    const int method = Le16(zip, at + 10);
    const uint32_t compressed = Le32(zip, at + 20);
    const uint32_t uncompressed = Le32(zip, at + 24);
    const int name_len = Le16(zip, at + 28);
    const int extra_len = Le16(zip, at + 30);
    const int comment_len = Le16(zip, at + 32);
    const uint32_t local = Le32(zip, at + 42);
    const std::string entry = zip.substr(at + 46, name_len);
    at += 46 + name_len + extra_len + comment_len;
    if (entry != wanted) continue;
    if (local + 30 > zip.size()) return Fail(error, path + ": corrupt zip local header");
    const size_t data_at = local + 30 + Le16(zip, local + 26) + Le16(zip, local + 28);
    if (data_at + compressed > zip.size()) return Fail(error, path + ": truncated " + entry);
    std::string bytes;
    if (method == 0) {
      bytes = zip.substr(data_at, compressed);
    } else if (method == 8) {
      bytes.resize(uncompressed);
      z_stream stream{};
      if (inflateInit2(&stream, -MAX_WBITS) != Z_OK) return Fail(error, path + ": zlib failed");
      stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(zip.data() + data_at));
      stream.avail_in = compressed;
      stream.next_out = reinterpret_cast<Bytef*>(bytes.data());
      stream.avail_out = uncompressed;
      const int status = inflate(&stream, Z_FINISH);
      inflateEnd(&stream);
      if (status != Z_STREAM_END) return Fail(error, path + ": " + entry + " does not inflate");
    } else {
      return Fail(error, path + ": " + entry + " uses zip method " + std::to_string(method) +
                             ", expected stored (0) or deflate (8)");
    }
    return ParseNpy(bytes, path + ":" + entry, array, error);
  }
  return Fail(error, path + ": no array named " + name);
}

}  // namespace fathom
