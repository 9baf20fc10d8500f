# The phone viewer: bundled by esbuild (npm) into build/ui_web, served by fathomd.
find_program(FATHOM_NODE node)
file(GLOB FATHOM_UI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*)
set(FATHOM_UI_DIR ${PROJECT_BINARY_DIR}/ui_web CACHE INTERNAL "The built viewer")
if(FATHOM_NODE AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/esbuild)
  add_custom_command(
    OUTPUT ${FATHOM_UI_DIR}/index.html ${FATHOM_UI_DIR}/main.js ${FATHOM_UI_DIR}/report.js
           ${FATHOM_UI_DIR}/report.css
    COMMAND ${FATHOM_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs --out ${FATHOM_UI_DIR}
    DEPENDS ${FATHOM_UI_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs
            ${CMAKE_CURRENT_SOURCE_DIR}/icon_png.mjs
            ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "Bundling the phone viewer (esbuild) into ${FATHOM_UI_DIR}"
    VERBATIM)
  add_custom_target(fathom_ui_web ALL DEPENDS ${FATHOM_UI_DIR}/index.html)
else()
  message(WARNING "ui_web: node or ui_web/node_modules missing (run toolchain/install-deps.sh); "
                  "the viewer is not built")
  add_custom_target(fathom_ui_web)
endif()
