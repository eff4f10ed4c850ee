# The live dashboard wentwrongd serves at / (docs/dashboard.md): our page
# (index.html, app.js, sse.js, style.css) and uPlot's dist files from npm,
# copied into <build>/dashboard/, the folder wentwrongd finds beside its
# bin/.
# `npm ci` installs exactly package-lock.json (uPlot, and playwright-core
# for the browser test) into <build>/dashboard-npm/; it runs again only
# when the lock changes. Node and npm come from scripts/install-deps.sh.
find_program(WENTWRONG_NPM npm)
find_program(WENTWRONG_NODE node)
if(NOT WENTWRONG_NPM OR NOT WENTWRONG_NODE)
  message(WARNING "node or npm not found: the dashboard page and its browser "
                  "test are left out (scripts/install-deps.sh installs them)")
  return()
endif()

set(npm_dir ${CMAKE_BINARY_DIR}/dashboard-npm)
set(out_dir ${CMAKE_BINARY_DIR}/dashboard)
set(page_files index.html fleet.html app.js common.js fleet.js record.js sse.js style.css)
set(uplot_dist ${npm_dir}/node_modules/uplot/dist)
set(npm_stamp ${npm_dir}/npm-ci.stamp)

add_custom_command(
  OUTPUT ${npm_stamp}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${npm_dir}
  COMMAND ${CMAKE_COMMAND} -E copy package.json package-lock.json ${npm_dir}
  COMMAND ${WENTWRONG_NPM} ci --prefix ${npm_dir} --no-audit --no-fund
          --prefer-offline --loglevel=error
  COMMAND ${CMAKE_COMMAND} -E touch ${npm_stamp}
  DEPENDS package.json package-lock.json
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  COMMENT "dashboard: npm ci from package-lock.json"
  VERBATIM)

set(outputs "")
foreach(file ${page_files})
  list(APPEND outputs ${out_dir}/${file})
endforeach()
list(APPEND outputs ${out_dir}/vendor/uPlot.iife.min.js
     ${out_dir}/vendor/uPlot.min.css ${out_dir}/vendor/uPlot.LICENSE)
add_custom_command(
  OUTPUT ${outputs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${out_dir}/vendor
  COMMAND ${CMAKE_COMMAND} -E copy ${page_files} ${out_dir}
  COMMAND ${CMAKE_COMMAND} -E copy ${uplot_dist}/uPlot.iife.min.js
          ${uplot_dist}/uPlot.min.css ${out_dir}/vendor
  COMMAND ${CMAKE_COMMAND} -E copy ${npm_dir}/node_modules/uplot/LICENSE
          ${out_dir}/vendor/uPlot.LICENSE
  DEPENDS ${page_files} ${npm_stamp}
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  COMMENT "dashboard: the page and uPlot into ${out_dir}"
  VERBATIM)
add_custom_target(dashboard ALL DEPENDS ${outputs})

# The browser test: Debian's chromium, headless, driven by playwright-core,
# loads the page from a real wentwrongd while `wentwrong replay --realtime`
# streams a sample episode; it saves <build>/dashboard-test/dashboard.png.
add_test(NAME DashboardBrowserTest
  COMMAND ${WENTWRONG_NODE} ${PROJECT_SOURCE_DIR}/tests/dashboard/browser_test.cjs
          --bin ${CMAKE_BINARY_DIR}/bin
          --modules ${npm_dir}/node_modules
          --models ${PROJECT_SOURCE_DIR}/models
          --episode ${PROJECT_SOURCE_DIR}/data/sample/episodes/ep004-dis-pick.jsonl
          --out ${CMAKE_BINARY_DIR}/dashboard-test)
set_tests_properties(DashboardBrowserTest PROPERTIES TIMEOUT 120)

# The same with bearer tokens (wentwrongd --tokens-file): the page asks for
# a token, shows the server's refusals, takes one from #token=..., and then
# streams as above. Skipped (exit 77) by a wentwrongd without the flag.
add_test(NAME DashboardBrowserTokensTest
  COMMAND ${WENTWRONG_NODE} ${PROJECT_SOURCE_DIR}/tests/dashboard/browser_test.cjs
          --bin ${CMAKE_BINARY_DIR}/bin
          --modules ${npm_dir}/node_modules
          --models ${PROJECT_SOURCE_DIR}/models
          --episode ${PROJECT_SOURCE_DIR}/data/sample/episodes/ep004-dis-pick.jsonl
          --out ${CMAKE_BINARY_DIR}/dashboard-test
          --tokens on)
set_tests_properties(DashboardBrowserTokensTest PROPERTIES TIMEOUT 150
                     SKIP_RETURN_CODE 77)

# The page's event stream reader (sse.js) under node, against node's own
# HTTP server: the format, reconnection, refusals. No browser needed.
add_test(NAME DashboardSseTest
  COMMAND ${WENTWRONG_NODE} ${PROJECT_SOURCE_DIR}/tests/dashboard/sse_test.cjs
          --sse ${CMAKE_CURRENT_SOURCE_DIR}/sse.js)
set_tests_properties(DashboardSseTest PROPERTIES TIMEOUT 120)

# The fleet view and the episode page over a real store (SQLite in a
# temporary folder): the sample episodes replayed as two robots, the counts
# and lists of the fleet view, a recorded episode's charts, a correction
# refused to a token without the label scope (403) and with a bad onset
# (400), then saved, and the listing and the counts showing it.
add_test(NAME DashboardFleetTest
  COMMAND ${WENTWRONG_NODE} ${PROJECT_SOURCE_DIR}/tests/dashboard/fleet_test.cjs
          --bin ${CMAKE_BINARY_DIR}/bin
          --modules ${npm_dir}/node_modules
          --models ${PROJECT_SOURCE_DIR}/models
          --data ${PROJECT_SOURCE_DIR}/data/sample
          --out ${CMAKE_BINARY_DIR}/dashboard-test)
set_tests_properties(DashboardFleetTest PROPERTIES TIMEOUT 150)
