// Files the web server hands out: safe path resolution, MIME types, survey list and tar stream.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fathom::web {

// Maps a request target ("/js/main.js?x=1") to a file under `root`. Rejects (false, with the
// reason in `error`) anything that could leave root: "..", backslashes, NUL, hidden segments,
// symlinks pointing outside. A directory resolves to its index.html. Does not check existence
// of the final file beyond canonicalisation.
bool ResolveStaticPath(const std::filesystem::path& root, std::string_view target,
                       std::filesystem::path* path, std::string* error);

// Percent-decodes a URL path; false on a malformed escape.
bool PercentDecode(std::string_view in, std::string* out);

// "text/html; charset=utf-8", "text/javascript", ... by extension; octet-stream otherwise.
const char* MimeType(const std::filesystem::path& path);

// A survey folder name is one path segment: [A-Za-z0-9._-]{1,128}, not starting with '.'.
bool ValidSurveyName(std::string_view name);

// {"surveys": [{"name", "bytes", "files", "modified_unix_s"}...]} newest first.
nlohmann::json ListSurveys(const std::filesystem::path& surveys_dir);

// A survey folder as a POSIX ustar stream, produced in pieces so it can be sent while it is
// read. The file list and sizes are fixed at Open(): a file that grows is cut at that size, one
// that shrinks is padded with zeros, so TotalBytes() (the Content-Length) always holds.
class TarStream {
 public:
  TarStream() = default;
  ~TarStream();
  TarStream(const TarStream&) = delete;
  TarStream& operator=(const TarStream&) = delete;

  // Lists `dir` recursively (regular files, no symlinks); entries are named "<prefix>/<rel>".
  bool Open(const std::filesystem::path& dir, const std::string& prefix, std::string* error);
  uint64_t TotalBytes() const { return total_bytes_; }
  std::size_t files() const { return entries_.size(); }
  // Fills up to buffer.size() bytes (a multiple of 512 works best); returns the count, 0 at the
  // end. A file that cannot be read is sent as zeros and counted in read_errors().
  std::size_t Read(std::span<uint8_t> buffer);
  bool Done() const { return emitted_ >= total_bytes_; }
  int read_errors() const { return read_errors_; }

 private:
  struct Entry {
    std::filesystem::path path;
    std::string name;  // inside the archive
    uint64_t size = 0;
    int64_t mtime = 0;
  };
  void FillHeader(const Entry& e, uint8_t* block) const;

  std::vector<Entry> entries_;
  uint64_t total_bytes_ = 0;
  uint64_t emitted_ = 0;
  // Position: entry index, and bytes of that entry's record (header + data + padding) emitted.
  std::size_t index_ = 0;
  uint64_t offset_ = 0;
  std::FILE* file_ = nullptr;
  int read_errors_ = 0;
};

}  // namespace fathom::web
