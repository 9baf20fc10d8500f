// Fuzz harness: the web server's request target and header code (firmware/web/http_files.h):
// static path resolution under a viewer folder (with a symlink out of it), percent decoding,
// the Host check, the token in a target or Authorization header, survey names. The input is
// "target\nhost\nauthorization" (missing parts are empty).
#include "firmware/web/http_files.h"
#include "tests/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace {
namespace fs = std::filesystem;

// The viewer folder: index.html, js/main.js, a hidden file and a symlink to outside.
const fs::path& ViewerRoot() {
  static const fs::path root = [] {
    const fs::path r = fathom::fuzz::ScratchDir() / "ui";
    fathom::fuzz::WriteWhole(r / "index.html", "<html></html>");
    fathom::fuzz::WriteWhole(r / "js" / "main.js", "main();");
    fathom::fuzz::WriteWhole(r / ".secret", "no");
    fathom::fuzz::WriteWhole(r.parent_path() / "outside.txt", "no");
    std::error_code ec;
    fs::create_symlink(r.parent_path() / "outside.txt", r / "out", ec);
    return fs::canonical(r);
  }();
  return root;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view in(reinterpret_cast<const char*>(data), size);
  const size_t a = in.find('\n');
  const std::string_view target = in.substr(0, a);
  std::string_view rest = a == std::string_view::npos ? std::string_view() : in.substr(a + 1);
  const size_t b = rest.find('\n');
  const std::string_view host = rest.substr(0, b);
  const std::string_view authorization =
      b == std::string_view::npos ? std::string_view() : rest.substr(b + 1);

  fs::path path;
  std::string error;
  if (fathom::web::ResolveStaticPath(ViewerRoot(), target, &path, &error)) {
    // Whatever it resolves to lies inside the viewer folder.
    const std::string p = path.lexically_normal().string();
    const std::string r = ViewerRoot().string() + "/";
    if (p.compare(0, r.size(), r) != 0 && p != ViewerRoot().string()) __builtin_trap();
  } else if (error.empty()) {
    __builtin_trap();
  }
  std::string decoded;
  fathom::web::PercentDecode(target, &decoded);
  fathom::web::HostAllowed(host, {"fathom", "fathom.local"});
  fathom::web::RequestToken(authorization, target);
  fathom::web::ValidSurveyName(target);
  return 0;
}
