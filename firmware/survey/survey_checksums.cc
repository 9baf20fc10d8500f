#include "firmware/survey/survey_checksums.h"

#include "firmware/survey/survey_format.h"

#include <nettle/sha2.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

namespace fathom {
namespace {

namespace fs = std::filesystem;

bool Listed(const fs::path& path) {
  const std::string name = path.filename().string();
  return name != kSha256Sums && name != ".reserve" && path.extension() != ".tmp";
}

}  // namespace

bool Sha256File(const std::string& path, std::string* hex) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  sha256_ctx ctx;
  sha256_init(&ctx);
  std::vector<char> buffer(1 << 16);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const std::streamsize n = in.gcount();
    if (n > 0)
      sha256_update(&ctx, static_cast<size_t>(n), reinterpret_cast<uint8_t*>(buffer.data()));
  }
  if (in.bad()) return false;
  uint8_t digest[SHA256_DIGEST_SIZE];
  sha256_digest(&ctx, sizeof(digest), digest);
  hex->clear();
  char byte[3];
  for (uint8_t d : digest) {
    std::snprintf(byte, sizeof(byte), "%02x", d);
    hex->append(byte);
  }
  return true;
}

bool WriteSurveyChecksums(const std::string& dir, std::string* error) {
  std::vector<std::string> files;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code ec2;
    if (!it->is_regular_file(ec2) || it->is_symlink(ec2) || !Listed(it->path())) continue;
    files.push_back(it->path().lexically_relative(dir).generic_string());
  }
  if (ec) {
    *error = dir + ": cannot list the folder for SHA256SUMS: " + ec.message();
    return false;
  }
  std::sort(files.begin(), files.end());
  std::string text, hex;
  for (const std::string& rel : files) {
    if (!Sha256File(dir + "/" + rel, &hex)) {
      *error = dir + "/" + rel + ": cannot be read for SHA256SUMS";
      return false;
    }
    text += hex + "  " + rel + "\n";
  }
  const std::string path = dir + "/" + kSha256Sums, tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) {
      *error = tmp + ": cannot write";
      return false;
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    *error = path + ": cannot rename into place: " + ec.message();
    return false;
  }
  return true;
}

bool VerifySurveyChecksums(const std::string& dir, std::vector<std::string>* problems,
                           std::string* error) {
  problems->clear();
  std::string text;
  if (!ReadTextFile(dir + "/" + kSha256Sums, &text)) {
    *error = std::string(kSha256Sums) + ": missing";
    return false;
  }
  std::istringstream lines(text);
  std::string line, hex;
  int line_no = 0;
  while (std::getline(lines, line)) {
    ++line_no;
    if (line.size() < 67 || line.compare(64, 2, "  ") != 0) {
      *error = std::string(kSha256Sums) + ": line " + std::to_string(line_no) +
               ": expected '<64 hex digits>  <path>'";
      return false;
    }
    const std::string rel = line.substr(66);
    if (!Sha256File(dir + "/" + rel, &hex)) {
      problems->push_back(std::string(kSha256Sums) + ": " + rel + ": missing");
    } else if (hex != line.substr(0, 64)) {
      problems->push_back(std::string(kSha256Sums) + ": " + rel + ": differs from its checksum");
    }
  }
  return true;
}

}  // namespace fathom
