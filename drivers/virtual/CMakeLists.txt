# The virtual rig: rendered stereo worlds with exact ground truth (fathom_drivers_virtual_render)
# served as two GigE Vision cameras over loopback (fathom_drivers_virtual_rig).
fathom_module(NAME fathom_drivers_virtual_render
  SOURCES texture.cc camera_path.cc scene.cc rig_model.cc renderer.cc water.cc euroc_writer.cc
  DEPS fathom_slam_base fathom_slam_camera opencv_core opencv_imgproc opencv_imgcodecs
  PRIVATE_DEPS yaml-cpp Threads::Threads)
# The renderer reads neither errno nor FP exception flags: without both GCC keeps its pixel
# loops scalar (square roots, and FP arithmetic under a select). Results do not change. GCC's
# -O2 cost model also refuses loops of unknown length (image rows): use the -O3 one there.
set(fathom_renderer_flags -fno-math-errno -fno-trapping-math)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  list(APPEND fathom_renderer_flags -fvect-cost-model=dynamic)
endif()
set_source_files_properties(renderer.cc water.cc PROPERTIES COMPILE_OPTIONS "${fathom_renderer_flags}")

fathom_test(NAME camera_path_test SOURCES camera_path_test.cc DEPS fathom_drivers_virtual_render)
fathom_test(NAME render_geometry_test SOURCES render_geometry_test.cc
  DEPS fathom_drivers_virtual_render opencv_calib3d)
fathom_test(NAME radiometry_test SOURCES radiometry_test.cc DEPS fathom_drivers_virtual_render)

# The two GigE Vision cameras need Aravis (libaravis-dev; see toolchain/packages-apt.txt).
if(TARGET PkgConfig::ARAVIS)
  fathom_module(NAME fathom_drivers_virtual_rig
    SOURCES virtual_rig.cc
    DEPS fathom_drivers_virtual_render PkgConfig::ARAVIS
    PRIVATE_DEPS yaml-cpp)
  add_executable(fathom-virtual-rig virtual_rig_main.cc)
  target_link_libraries(fathom-virtual-rig PRIVATE fathom_drivers_virtual_rig CLI11::CLI11)
  fathom_apply_warnings(fathom-virtual-rig)

  fathom_test(NAME virtual_rig_test SOURCES virtual_rig_test.cc
    DEPS fathom_drivers_virtual_rig PkgConfig::ARAVIS TIMEOUT 240)
  if(TARGET drivers_virtual_virtual_rig_test)
    target_compile_definitions(drivers_virtual_virtual_rig_test PRIVATE
      FATHOM_VIRTUAL_RIG_BIN="$<TARGET_FILE:fathom-virtual-rig>")
    add_dependencies(drivers_virtual_virtual_rig_test fathom-virtual-rig)
    set_tests_properties(drivers/virtual/virtual_rig_test PROPERTIES RESOURCE_LOCK gige)
  endif()
  # Start-up time (exec until both cameras answer arv_camera_new); takes the network lock.
  fathom_benchmark(NAME virtual_rig_startup_bench SOURCES rig_startup_bench.cc
    DEPS PkgConfig::ARAVIS)
  if(TARGET virtual_rig_startup_bench)
    add_dependencies(virtual_rig_startup_bench fathom-virtual-rig)
  endif()
endif()

fathom_benchmark(NAME virtual_render_bench SOURCES render_bench.cc DEPS fathom_drivers_virtual_render)
fathom_test(NAME water_test SOURCES water_test.cc DEPS fathom_drivers_virtual_render)
