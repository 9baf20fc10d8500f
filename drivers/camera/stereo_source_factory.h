// The factory that picks a StereoSource backend by the name fathom.yaml gives.
#pragma once

#include "drivers/camera/stereo_source.h"

#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace fathom {

// A new, unopened source for `backend` ("aravis", "libcamera", "v4l2", "replay", or a name
// added with RegisterStereoSourceBackend); nullptr and `*error` set ("cameras.backend: 'foo'
// is not a known backend (built: aravis, replay)") when there is none. Link
// fathom_drivers_camera_factory, which links every backend this build has.
std::unique_ptr<StereoSource> CreateStereoSource(std::string_view backend, std::string* error);
// Backend names available in this build, built-ins first.
std::vector<std::string> StereoSourceBackends();
// Adds (or replaces) a backend by name, e.g. a fake in a test. Not thread-safe with Create.
void RegisterStereoSourceBackend(std::string name,
                                 std::function<std::unique_ptr<StereoSource>()> make);

}  // namespace fathom
