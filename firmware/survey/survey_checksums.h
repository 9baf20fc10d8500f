// SHA256SUMS in a survey folder: the SHA-256 of every file, in `sha256sum` form, written when
// the survey closes (and after `fathom survey check` repairs it), verified by the check.
// Any thread; plain file I/O.
#pragma once

#include <string>
#include <vector>

namespace fathom {

inline constexpr const char* kSha256Sums = "SHA256SUMS";

// The SHA-256 (lower-case hex) of a file's bytes; false when it cannot be read.
bool Sha256File(const std::string& path, std::string* hex);
// Writes DIR/SHA256SUMS (write-then-rename): one "HEX  relative/path" line per regular file
// below DIR in name order, leaving out SHA256SUMS itself, the writer's `.reserve` and `*.tmp`.
// `coreutils`' `sha256sum -c SHA256SUMS` run in DIR checks it. False with a sentence on error.
bool WriteSurveyChecksums(const std::string& dir, std::string* error);
// Checks DIR/SHA256SUMS against the files; `problems` gets one sentence per file that is
// missing or differs (empty when all match). False when SHA256SUMS is missing or malformed.
bool VerifySurveyChecksums(const std::string& dir, std::vector<std::string>* problems,
                           std::string* error);

}  // namespace fathom
