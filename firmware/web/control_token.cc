// The control token: generation, storage beside the config, constant-time comparison.
#include "firmware/web/control_token.h"

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <random>

namespace fathom::web {

std::string GenerateControlToken() {
  std::random_device device;  // /dev/urandom on Linux
  static constexpr char kHex[] = "0123456789abcdef";
  std::string token;
  for (int i = 0; i < 4; ++i) {
    uint32_t word = device();
    for (int j = 0; j < 8; ++j) {
      token.push_back(kHex[word & 0xF]);
      word >>= 4;
    }
  }
  return token;
}

bool LoadOrCreateControlToken(const std::filesystem::path& path, std::string* token,
                              std::string* error) {
  std::error_code ec;
  if (std::filesystem::exists(path, ec)) {
    std::ifstream in(path);
    std::string line;
    if (!in || !std::getline(in, line)) {
      *error = "control token file " + path.string() + " cannot be read";
      return false;
    }
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.size() < 16 || line.size() > 128) {
      *error = "control token file " + path.string() +
               " must hold one token of 16 to 128 characters on its first line";
      return false;
    }
    *token = line;
    return true;
  }
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path(), ec);
  const std::string fresh = GenerateControlToken();
  const mode_t old_mask = ::umask(077);
  std::ofstream out(path, std::ios::trunc);
  out << fresh << "\n";
  out.close();
  ::umask(old_mask);
  if (!out) {
    *error =
        "control token file " + path.string() + " cannot be written (" + std::strerror(errno) + ")";
    return false;
  }
  *token = fresh;
  return true;
}

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
  // Compare over the expected length whatever the candidate's, folding the length mismatch in.
  volatile unsigned char diff = a.size() == b.size() ? 0 : 1;
  const std::size_t n = b.size();
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char ca = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    diff = diff | (ca ^ static_cast<unsigned char>(b[i]));
  }
  return diff == 0 && !b.empty();
}

}  // namespace fathom::web
