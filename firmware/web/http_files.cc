// Static-file resolution, MIME types, the survey list and the ustar stream of a survey folder.
#include "firmware/web/http_files.h"

#include <nettle/sha2.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>

namespace fathom::web {
namespace fs = std::filesystem;

namespace {

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// True if `path` is `root` or inside it (both canonical).
bool IsInside(const fs::path& root, const fs::path& path) {
  auto r = root.begin();
  auto p = path.begin();
  for (; r != root.end(); ++r, ++p) {
    if (p == path.end() || *r != *p) return false;
  }
  return true;
}

int64_t UnixSeconds(fs::file_time_type t) {
  using namespace std::chrono;
  const auto sys = time_point_cast<seconds>(file_clock::to_sys(t));
  return sys.time_since_epoch().count();
}

void WriteOctal(uint64_t value, std::size_t width, char* out) {
  // width-1 octal digits, then NUL.
  out[width - 1] = '\0';
  for (std::size_t i = width - 1; i-- > 0;) {
    out[i] = static_cast<char>('0' + (value & 7));
    value >>= 3;
  }
}

uint64_t RecordBytes(uint64_t size) { return 512 + (size + 511) / 512 * 512; }

// Splits an archive name into ustar's prefix (≤ 155) and name (≤ 100) fields.
bool SplitUstarName(const std::string& full, std::string* prefix, std::string* name) {
  if (full.size() <= 100) {
    prefix->clear();
    *name = full;
    return true;
  }
  for (std::size_t slash = full.find('/'); slash != std::string::npos;
       slash = full.find('/', slash + 1)) {
    if (slash <= 155 && full.size() - slash - 1 <= 100) {
      *prefix = full.substr(0, slash);
      *name = full.substr(slash + 1);
      return true;
    }
  }
  return false;
}

}  // namespace

bool PercentDecode(std::string_view in, std::string* out) {
  out->clear();
  out->reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i] != '%') {
      out->push_back(in[i]);
      continue;
    }
    if (i + 2 >= in.size()) return false;
    const int hi = HexValue(in[i + 1]);
    const int lo = HexValue(in[i + 2]);
    if (hi < 0 || lo < 0) return false;
    out->push_back(static_cast<char>(hi * 16 + lo));
    i += 2;
  }
  return true;
}

bool ResolveStaticPath(const fs::path& root, std::string_view target, fs::path* path,
                       std::string* error) {
  if (target.empty() || target[0] != '/') {
    *error = "request target must start with '/'";
    return false;
  }
  target = target.substr(0, target.find_first_of("?#"));
  std::string decoded;
  if (!PercentDecode(target, &decoded)) {
    *error = "request target has a malformed %-escape";
    return false;
  }
  if (decoded.find('\0') != std::string::npos || decoded.find('\\') != std::string::npos) {
    *error = "request target contains NUL or a backslash";
    return false;
  }
  // Every segment must be an ordinary name: no "..", ".", or hidden files.
  fs::path rel;
  std::size_t start = 1;
  while (start <= decoded.size()) {
    std::size_t end = decoded.find('/', start);
    if (end == std::string::npos) end = decoded.size();
    const std::string_view seg(decoded.data() + start, end - start);
    if (!seg.empty()) {
      if (seg[0] == '.') {
        *error = "request target has a segment starting with '.'";
        return false;
      }
      rel /= std::string(seg);
    }
    start = end + 1;
  }
  std::error_code ec;
  const fs::path canonical_root = fs::canonical(root, ec);
  if (ec) {
    *error = "static directory " + root.string() + " does not exist";
    return false;
  }
  fs::path candidate = fs::weakly_canonical(canonical_root / rel, ec);
  if (ec || !IsInside(canonical_root, candidate)) {
    *error = "request target resolves outside the served directory";
    return false;
  }
  if (fs::is_directory(candidate, ec)) candidate /= "index.html";
  *path = candidate;
  return true;
}

const char* MimeType(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  struct Pair {
    const char* ext;
    const char* mime;
  };
  static constexpr Pair kTypes[] = {
      {".html", "text/html; charset=utf-8"},
      {".htm", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".webmanifest", "application/manifest+json"},
      {".map", "application/json"},
      {".svg", "image/svg+xml"},
      {".png", "image/png"},
      {".jpg", "image/jpeg"},
      {".jpeg", "image/jpeg"},
      {".ico", "image/x-icon"},
      {".txt", "text/plain; charset=utf-8"},
      {".wasm", "application/wasm"},
      {".woff2", "font/woff2"},
      {".tar", "application/x-tar"},
  };
  for (const auto& t : kTypes) {
    if (ext == t.ext) return t.mime;
  }
  return "application/octet-stream";
}

bool HostAllowed(std::string_view host, const std::vector<std::string>& names) {
  if (host.empty()) return false;
  std::string_view name = host;
  if (name.front() == '[') {  // [v6]:port
    const size_t close = name.find(']');
    if (close == std::string_view::npos) return false;
    const std::string_view rest = name.substr(close + 1);
    if (!rest.empty() && rest.front() != ':') return false;
    const std::string_view inside = name.substr(1, close - 1);
    return !inside.empty() && std::all_of(inside.begin(), inside.end(), [](char c) {
      return std::isxdigit(static_cast<unsigned char>(c)) || c == ':' || c == '.';
    });
  }
  const size_t colon = name.rfind(':');
  if (colon != std::string_view::npos) {
    const std::string_view port = name.substr(colon + 1);
    if (port.empty() || port.size() > 5 ||
        !std::all_of(port.begin(), port.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      return false;
    }
    name = name.substr(0, colon);
  }
  if (name.empty()) return false;
  // An IPv4 literal: four decimal parts of at most three digits.
  int parts = 0;
  bool ipv4 = true;
  for (size_t start = 0; start <= name.size() && ipv4;) {
    const size_t dot = std::min(name.find('.', start), name.size());
    const std::string_view part = name.substr(start, dot - start);
    ipv4 = !part.empty() && part.size() <= 3 &&
           std::all_of(part.begin(), part.end(), [](char c) { return c >= '0' && c <= '9'; }) &&
           std::stoi(std::string(part)) <= 255;
    ++parts;
    start = dot + 1;
    if (dot == name.size()) break;
  }
  if (ipv4 && parts == 4) return true;
  std::string lower(name);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower == "localhost") return true;
  for (const std::string& n : names) {
    std::string l(n);
    std::transform(l.begin(), l.end(), l.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (!l.empty() && l == lower) return true;
  }
  return false;
}

std::string RequestToken(std::string_view authorization, std::string_view target) {
  constexpr std::string_view kBearer = "Bearer ";
  if (authorization.size() > kBearer.size() && authorization.substr(0, kBearer.size()) == kBearer) {
    return std::string(authorization.substr(kBearer.size()));
  }
  const size_t q = target.find('?');
  if (q == std::string_view::npos) return "";
  std::string_view query = target.substr(q + 1);
  while (!query.empty()) {
    const size_t amp = std::min(query.find('&'), query.size());
    const std::string_view pair = query.substr(0, amp);
    if (pair.substr(0, 6) == "token=") {
      std::string decoded;
      return PercentDecode(pair.substr(6), &decoded) ? decoded : "";
    }
    query = amp < query.size() ? query.substr(amp + 1) : std::string_view();
  }
  return "";
}

bool ValidSurveyName(std::string_view name) {
  if (name.empty() || name.size() > 128 || name[0] == '.') return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

nlohmann::json ListSurveys(const fs::path& surveys_dir) {
  nlohmann::json list = nlohmann::json::array();
  std::error_code ec;
  struct Item {
    std::string name;
    uint64_t bytes = 0;
    uint64_t files = 0;
    int64_t modified = 0;
  };
  std::vector<Item> items;
  for (fs::directory_iterator it(surveys_dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (!ValidSurveyName(name) || !it->is_directory(ec) || it->is_symlink(ec)) continue;
    Item item{name};
    item.modified = UnixSeconds(it->last_write_time(ec));
    std::error_code ec2;
    for (fs::recursive_directory_iterator f(it->path(), ec2), fend; !ec2 && f != fend;
         f.increment(ec2)) {
      if (f->is_regular_file(ec2) && !f->is_symlink(ec2)) {
        item.bytes += f->file_size(ec2);
        ++item.files;
      }
    }
    items.push_back(std::move(item));
  }
  std::sort(items.begin(), items.end(), [](const Item& a, const Item& b) {
    return a.modified != b.modified ? a.modified > b.modified : a.name < b.name;
  });
  for (const auto& i : items) {
    list.push_back({{"name", i.name},
                    {"bytes", i.bytes},
                    {"files", i.files},
                    {"modified_unix_s", i.modified},
                    {"download", "/api/surveys/" + i.name + ".tar"}});
  }
  return {{"surveys", list}};
}

struct TarStream::Sha256 {
  sha256_ctx ctx;
};

namespace {
std::string HexDigest(sha256_ctx* ctx) {
  uint8_t digest[SHA256_DIGEST_SIZE];
  sha256_digest(ctx, sizeof(digest), digest);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  for (uint8_t b : digest) {
    hex.push_back(kHex[b >> 4]);
    hex.push_back(kHex[b & 15]);
  }
  return hex;
}
}  // namespace

TarStream::TarStream() = default;

TarStream::~TarStream() {
  if (file_ != nullptr) std::fclose(file_);
}

bool TarStream::Open(const fs::path& dir, const std::string& prefix, std::string* error) {
  entries_.clear();
  failure_.clear();
  checksums_.clear();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    *error = "survey folder " + dir.string() + " does not exist";
    return false;
  }
  uint64_t checksums_bytes = 0;
  for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code ec2;
    if (it->is_directory(ec2) && !it->is_symlink(ec2)) continue;
    const std::string filename = it->path().filename().string();
    // The writer's temporary files come and go while a survey is written.
    if (it->path().extension() == ".tmp" || filename == ".reserve") continue;
    Entry e;
    e.path = it->path();
    e.rel = it->path().lexically_relative(dir).generic_string();  // not through symlinks
    // A closed survey's own SHA256SUMS: the stream's last entry replaces it (same files).
    if (e.rel == kChecksumsName) continue;
    e.name = prefix + "/" + e.rel;
    std::string p, n;
    if (it->is_symlink(ec2) || !it->is_regular_file(ec2)) {
      *error = "survey folder " + dir.string() + ": " + e.rel + " is not a regular file";
      return false;
    }
    e.size = it->file_size(ec2);
    e.mtime = UnixSeconds(it->last_write_time(ec2));
    if (ec2 || e.size >= (uint64_t{1} << 33) || !SplitUstarName(e.name, &p, &n)) {
      *error = "survey folder " + dir.string() + ": " + e.rel +
               " cannot be archived (unreadable, 8 GiB or more, or a name too long for ustar)";
      return false;
    }
    checksums_bytes += 64 + 2 + e.rel.size() + 1;
    entries_.push_back(std::move(e));
  }
  if (ec) {
    *error = "survey folder " + dir.string() + " cannot be listed (" + ec.message() + ")";
    return false;
  }
  std::sort(entries_.begin(), entries_.end(),
            [](const Entry& a, const Entry& b) { return a.name < b.name; });
  Entry sums;
  sums.rel = kChecksumsName;
  sums.name = prefix + "/" + sums.rel;
  sums.size = checksums_bytes;
  sums.mtime = UnixSeconds(fs::file_time_type::clock::now());
  entries_.push_back(std::move(sums));
  total_bytes_ = 1024;  // two zero blocks end the archive
  for (const auto& e : entries_) total_bytes_ += RecordBytes(e.size);
  emitted_ = 0;
  index_ = 0;
  offset_ = 0;
  return true;
}

std::string TarStream::Checksums() const {
  std::string text;
  for (size_t i = 0; i + 1 < entries_.size(); ++i) {
    text += entries_[i].sha256 + "  " + entries_[i].rel + "\n";
  }
  return text;
}

// `step` bytes of `e`'s data at offset_ - 512; 0 (and failure_ set) when the file cannot be
// read or has shrunk.
std::size_t TarStream::ReadData(Entry& e, uint8_t* out, std::size_t step) {
  const uint64_t at = offset_ - 512;
  if (e.path.empty()) {  // SHA256SUMS
    if (checksums_.empty()) checksums_ = Checksums();
    if (checksums_.size() != e.size) {
      failure_ = e.name + ": the checksum list changed size";
      return 0;
    }
    std::memcpy(out, checksums_.data() + at, step);
    return step;
  }
  if (file_ == nullptr) {
    file_ = std::fopen(e.path.c_str(), "rb");
    if (file_ == nullptr) {
      failure_ = e.path.string() + ": cannot be read (" + std::strerror(errno) + ")";
      return 0;
    }
    sha_ = std::make_unique<Sha256>();
    sha256_init(&sha_->ctx);
  }
  std::fseek(file_, static_cast<long>(at), SEEK_SET);
  const std::size_t got = std::fread(out, 1, step, file_);
  if (got < step) {
    failure_ = e.path.string() + ": shrank or could not be read while it was being sent";
    return 0;
  }
  sha256_update(&sha_->ctx, step, out);
  if (at + step == e.size) e.sha256 = HexDigest(&sha_->ctx);
  return step;
}

void TarStream::FillHeader(const Entry& e, uint8_t* block) const {
  std::memset(block, 0, 512);
  char* h = reinterpret_cast<char*>(block);
  std::string prefix, name;
  SplitUstarName(e.name, &prefix, &name);
  std::memcpy(h, name.data(), name.size());
  WriteOctal(0644, 8, h + 100);
  WriteOctal(0, 8, h + 108);
  WriteOctal(0, 8, h + 116);
  WriteOctal(e.size, 12, h + 124);
  WriteOctal(static_cast<uint64_t>(std::max<int64_t>(0, e.mtime)), 12, h + 136);
  h[156] = '0';
  std::memcpy(h + 257, "ustar", 6);
  std::memcpy(h + 263, "00", 2);
  std::memcpy(h + 265, "fathom", 6);
  std::memcpy(h + 297, "fathom", 6);
  std::memcpy(h + 345, prefix.data(), prefix.size());
  std::memset(h + 148, ' ', 8);
  unsigned sum = 0;
  for (int i = 0; i < 512; ++i) sum += block[i];
  WriteOctal(sum, 7, h + 148);
  h[155] = ' ';
}

std::size_t TarStream::Read(std::span<uint8_t> buffer) {
  std::size_t n = 0;
  while (n < buffer.size() && emitted_ < total_bytes_ && failure_.empty()) {
    uint8_t* out = buffer.data() + n;
    const std::size_t space = buffer.size() - n;
    std::size_t step = 0;
    if (index_ >= entries_.size()) {
      step = static_cast<std::size_t>(std::min<uint64_t>(space, total_bytes_ - emitted_));
      std::memset(out, 0, step);
    } else {
      Entry& e = entries_[index_];
      const uint64_t record = RecordBytes(e.size);
      if (offset_ < 512) {
        uint8_t header[512];
        FillHeader(e, header);
        step = static_cast<std::size_t>(std::min<uint64_t>(space, 512 - offset_));
        std::memcpy(out, header + offset_, step);
      } else if (offset_ < 512 + e.size) {
        step = static_cast<std::size_t>(std::min<uint64_t>(space, 512 + e.size - offset_));
        if (ReadData(e, out, step) != step) break;
      } else {
        step = static_cast<std::size_t>(std::min<uint64_t>(space, record - offset_));
        std::memset(out, 0, step);
      }
      offset_ += step;
      if (offset_ >= record) {
        if (e.size == 0 && !e.path.empty()) {  // an empty file: the digest of nothing
          sha256_ctx empty;
          sha256_init(&empty);
          e.sha256 = HexDigest(&empty);
        }
        if (file_ != nullptr) std::fclose(file_);
        file_ = nullptr;
        ++index_;
        offset_ = 0;
      }
    }
    n += step;
    emitted_ += step;
  }
  return failure_.empty() ? n : 0;
}

}  // namespace fathom::web
