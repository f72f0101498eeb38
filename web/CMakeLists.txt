# frametree-web: the gateway (web/gateway/, C++), the page it serves (web/page/, bundled by
# esbuild at build time from the npm packages pinned in web/package-lock.json) and their
# tests (web/tests/, node). Built when Debian's libcpp-httplib-dev and libwebsocketpp-dev
# (with libasio-dev) are found; the page and the tests also need the npm packages installed
# by `scripts/install-deps.sh web` (FRAMETREE_WEB_NODE_MODULES).
find_package(PkgConfig)
if(PkgConfig_FOUND)
  pkg_check_modules(FRAMETREE_HTTPLIB IMPORTED_TARGET cpp-httplib)
endif()
find_package(websocketpp CONFIG QUIET)
find_path(FRAMETREE_ASIO_INCLUDE asio.hpp)
# The web.* tests are registered whatever is missing: a test whose prerequisite is missing
# exits 77 (skipped, with the reason), which scripts/test counts as a failure under CI=true.
function(frametree_web_skip_tests reason)
  if(FRAMETREE_BUILD_TESTS)
    foreach(t web.foxglove web.http_api web.shutdown web.browser web.engines)
      add_test(NAME ${t} COMMAND sh -c "echo \"${t} skipped: $1\" >&2; exit 77" sh "${reason}")
      set_tests_properties(${t} PROPERTIES SKIP_RETURN_CODE 77)
    endforeach()
  endif()
endfunction()
if(NOT FRAMETREE_HTTPLIB_FOUND OR NOT websocketpp_FOUND OR NOT FRAMETREE_ASIO_INCLUDE)
  message(STATUS "web/: libcpp-httplib-dev, libwebsocketpp-dev or libasio-dev not found: "
    "frametree-web is not built (scripts/install-deps.sh web)")
  frametree_web_skip_tests("libcpp-httplib-dev, libwebsocketpp-dev or libasio-dev not found \
at configure time: frametree-web is not built (scripts/install-deps.sh web)")
  return()
endif()
find_package(nlohmann_json 3 REQUIRED)

# websocketpp 0.8's headers do not compile as C++20: its one user is built as C++17.
add_library(frametree_web_ws OBJECT gateway/ws_endpoint.cc)
set_target_properties(frametree_web_ws PROPERTIES CXX_STANDARD 17)
target_include_directories(frametree_web_ws PRIVATE ${PROJECT_SOURCE_DIR} ${FRAMETREE_ASIO_INCLUDE})
# Standalone Asio (libasio-dev) under websocketpp, not Boost's.
target_compile_definitions(frametree_web_ws PRIVATE ASIO_STANDALONE)
target_link_libraries(frametree_web_ws PRIVATE websocketpp::websocketpp)
frametree_target_options(frametree_web_ws)

add_executable(frametree-web
  $<TARGET_OBJECTS:frametree_web_ws>
  gateway/main.cc
  gateway/upstream.cc
  gateway/tree_feed.cc
  gateway/json_out.cc
  gateway/foxglove_server.cc
  gateway/http_server.cc
  gateway/http_streams.cc
  # The CLI's JSON of a transform (TransformJson), so that the page's readout is what
  # `frametree lookup --json` prints.
  ${PROJECT_SOURCE_DIR}/client/cli_format.cc)
target_include_directories(frametree-web PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(frametree-web PRIVATE
  FRAMETREE_WEB_DEFAULT_ROOT="${CMAKE_BINARY_DIR}/web/page")
target_link_libraries(frametree-web PRIVATE frametree::client PkgConfig::FRAMETREE_HTTPLIB
  nlohmann_json::nlohmann_json absl::flags absl::flags_parse absl::flags_usage absl::str_format)
frametree_target_options(frametree-web)
frametree_binary(frametree-web)

# The page: web/page/index.html and the bundle of web/page/src/main.js, in build/web/page/.
set(FRAMETREE_WEB_NODE_MODULES /usr/local/share/frametree/web-node-modules/node_modules
  CACHE PATH "npm ci of web/package-lock.json (scripts/install-deps.sh web)")
find_program(FRAMETREE_NODE NAMES node nodejs)
set(page_out ${CMAKE_BINARY_DIR}/web/page)
if(FRAMETREE_NODE AND EXISTS ${FRAMETREE_WEB_NODE_MODULES}/.bin/esbuild)
  file(GLOB page_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/page/src/*.js)
  add_custom_command(OUTPUT ${page_out}/app.js ${page_out}/index.html ${page_out}/app.css
    COMMAND ${CMAKE_COMMAND} -E make_directory ${page_out}
    COMMAND ${CMAKE_COMMAND} -E env NODE_PATH=${FRAMETREE_WEB_NODE_MODULES}
      ${FRAMETREE_WEB_NODE_MODULES}/.bin/esbuild ${CMAKE_CURRENT_SOURCE_DIR}/page/src/main.js
      --bundle --minify --format=iife --target=es2020 --log-level=warning
      --outfile=${page_out}/app.js
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/page/index.html
      ${CMAKE_CURRENT_SOURCE_DIR}/page/app.css ${page_out}/
    DEPENDS ${page_sources} ${CMAKE_CURRENT_SOURCE_DIR}/page/index.html
      ${CMAKE_CURRENT_SOURCE_DIR}/page/app.css ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "Bundling the web page (esbuild)")
  add_custom_target(frametree_web_page ALL DEPENDS ${page_out}/app.js)
  set(FRAMETREE_WEB_PAGE ON)
else()
  message(WARNING "web/: node or ${FRAMETREE_WEB_NODE_MODULES} missing: the page is not "
    "bundled and the web.* tests exit 77 (scripts/install-deps.sh web)")
endif()

# The gateway's C++ is clang-formatted like the rest (scripts/check-format covers the other
# folders).
find_program(FRAMETREE_WEB_CLANG_FORMAT NAMES clang-format clang-format-14)
if(FRAMETREE_BUILD_TESTS AND FRAMETREE_WEB_CLANG_FORMAT)
  file(GLOB web_cxx ${CMAKE_CURRENT_SOURCE_DIR}/gateway/*.h ${CMAKE_CURRENT_SOURCE_DIR}/gateway/*.cc)
  add_test(NAME web.format COMMAND ${FRAMETREE_WEB_CLANG_FORMAT} --dry-run -Werror ${web_cxx}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endif()

if(FRAMETREE_BUILD_TESTS AND NOT FRAMETREE_WEB_PAGE)
  frametree_web_skip_tests("node or the npm packages (${FRAMETREE_WEB_NODE_MODULES}) not found \
at configure time: the page is not bundled (scripts/install-deps.sh web)")
elseif(FRAMETREE_BUILD_TESTS)
  find_program(FRAMETREE_CHROMIUM NAMES chromium chromium-browser)
  set(web_env "FRAMETREE_BUILD_DIR=${CMAKE_BINARY_DIR}"
    "NODE_PATH=${FRAMETREE_WEB_NODE_MODULES}" "FRAMETREE_REPO=${PROJECT_SOURCE_DIR}")
  add_test(NAME web.foxglove COMMAND ${FRAMETREE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/tests/foxglove_test.js)
  add_test(NAME web.http_api COMMAND ${FRAMETREE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/tests/http_api_test.js)
  add_test(NAME web.shutdown COMMAND ${FRAMETREE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/tests/shutdown_test.js)
  # Every installed npm package accepts Debian 12's node (18.19), the oldest the project runs on.
  add_test(NAME web.engines COMMAND ${FRAMETREE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/tests/engines_test.js)
  set_tests_properties(web.foxglove web.http_api web.shutdown web.engines PROPERTIES ENVIRONMENT "${web_env}"
    TIMEOUT 120 SKIP_RETURN_CODE 77)
  # Without chromium web.browser runs and exits 77 saying so (browser_test.js).
  add_test(NAME web.browser COMMAND ${FRAMETREE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/tests/browser_test.js)
  set_tests_properties(web.browser PROPERTIES
    ENVIRONMENT "${web_env};FRAMETREE_CHROMIUM=${FRAMETREE_CHROMIUM}" TIMEOUT 180
    SKIP_RETURN_CODE 77)
endif()

# The load of the gateway's benchmark (bench/web/web_bench.js): batches changing N frames.
add_executable(frametree-web-bench-writer ${PROJECT_SOURCE_DIR}/bench/web/writer.cc)
target_link_libraries(frametree-web-bench-writer PRIVATE frametree::client absl::flags
  absl::flags_parse absl::str_format)
frametree_target_options(frametree-web-bench-writer)
frametree_binary(frametree-web-bench-writer)
