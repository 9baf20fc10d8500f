# The Aravis backend (GigE Vision and USB3 Vision cameras); skipped when Aravis is absent.
if(NOT TARGET PkgConfig::ARAVIS)
  message(STATUS "Aravis not found: the aravis capture backend is not built")
  return()
endif()
fathom_module(NAME fathom_drivers_aravis
  SOURCES aravis_source.cc
  DEPS fathom_drivers_camera
  PRIVATE_DEPS PkgConfig::ARAVIS spdlog::spdlog)

# In-process GigE Vision fake cameras on loopback, for tests and the capture benchmark.
fathom_module(NAME fathom_drivers_aravis_fake
  SOURCES fake_gige_rig.cc
  DEPS fathom_slam_base PkgConfig::ARAVIS)
