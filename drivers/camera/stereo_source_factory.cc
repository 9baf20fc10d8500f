// The StereoSource factory: the built-in backends this build has (compile definitions set by
// drivers/camera/CMakeLists.txt) plus any registered at run time.
#include "drivers/camera/stereo_source_factory.h"

namespace fathom {
namespace {

using MakeFn = std::function<std::unique_ptr<StereoSource>()>;

std::vector<std::pair<std::string, MakeFn>>& Backends() {
  static std::vector<std::pair<std::string, MakeFn>> backends = [] {
    std::vector<std::pair<std::string, MakeFn>> b;
#ifdef FATHOM_HAVE_ARAVIS
    b.emplace_back("aravis", &NewAravisStereoSource);
#endif
#ifdef FATHOM_HAVE_LIBCAMERA
    b.emplace_back("libcamera", &NewLibcameraStereoSource);
#endif
#ifdef FATHOM_HAVE_V4L2
    b.emplace_back("v4l2", &NewV4l2StereoSource);
#endif
#ifdef FATHOM_HAVE_REPLAY
    b.emplace_back("replay", &NewReplayStereoSource);
#endif
    return b;
  }();
  return backends;
}

}  // namespace

std::unique_ptr<StereoSource> CreateStereoSource(std::string_view backend, std::string* error) {
  for (const auto& [name, make] : Backends()) {
    if (name == backend) return make();
  }
  if (error != nullptr) {
    std::string built;
    for (const auto& [name, make] : Backends()) built += (built.empty() ? "" : ", ") + name;
    *error = "cameras.backend: '" + std::string(backend) +
             "' is not a known backend (built: " + (built.empty() ? std::string("none") : built) +
             ")";
  }
  return nullptr;
}

std::vector<std::string> StereoSourceBackends() {
  std::vector<std::string> names;
  for (const auto& [name, make] : Backends()) names.push_back(name);
  return names;
}

void RegisterStereoSourceBackend(std::string name, MakeFn make) {
  for (auto& [existing, fn] : Backends()) {
    if (existing == name) {
      fn = std::move(make);
      return;
    }
  }
  Backends().emplace_back(std::move(name), std::move(make));
}

}  // namespace fathom
