cmake_minimum_required(VERSION 3.22)
project(dsmloop VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Release builds use -O2 (not CMake's default -O3) and no -march=native unless asked for.
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g -DNDEBUG")
option(DSMLOOP_NATIVE "Compile with -march=native" OFF)
option(DSMLOOP_BUILD_TESTS "Build the test suite" ON)
option(DSMLOOP_BUILD_BENCH "Build the benchmarks" ON)
option(DSMLOOP_FUZZ "Build the libFuzzer targets (clang only; scripts/fuzz.sh)" OFF)
if(DSMLOOP_NATIVE)
  add_compile_options(-march=native)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(DSMLOOP_FUZZ)
  # Everything (the project's code, not the system libraries) is built with coverage for libFuzzer,
  # AddressSanitizer (leaks included) and UndefinedBehaviorSanitizer (every report fatal), with
  # libstdc++'s assertions on (bounds checks).
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DSMLOOP_FUZZ needs clang (CXX=clang++); see scripts/fuzz.sh")
  endif()
  # -O2 (not -O1): Eigen's small fixed-size code must be inlined, or the coverage callbacks in its
  # many tiny functions make the camera models ~5x slower. No -DNDEBUG.
  set(CMAKE_CXX_FLAGS_RELEASE "-O2 -g")
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g")
  # EIGEN_NO_DEBUG: without it every coefficient access of Eigen's fixed-size code is a bounds
  # assertion, and libFuzzer's comparison tracing of those took half the time of the calibration
  # targets (perf); our code indexes them with constants, and AddressSanitizer still catches an
  # access outside an object.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -D_GLIBCXX_ASSERTIONS -DEIGEN_NO_DEBUG)
  add_link_options(-fsanitize=address,undefined)
  # The camera models' numeric code (Newton iterations of the distortions' inverse, 1600 border
  # rays per undistorter) without libFuzzer's comparison tracing, which took half of each
  # calibration execution (perf): edge coverage stays, the parsers keep the tracing.
  set_source_files_properties(${PROJECT_SOURCE_DIR}/src/io/camera.cpp PROPERTIES COMPILE_OPTIONS
                              "-fno-sanitize-coverage=trace-cmp")
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d video videoio)
find_package(Ceres REQUIRED)
find_package(TBB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)  # io: TUM monoVO images.zip

# One static library per module (src/<module>/*.cpp), so a module builds and tests on its own.
# All of them together form the `dsmloop` library target.
# dsmloop_module(NAME DEPS <modules and external targets>)
set(DSMLOOP_MODULES "")
function(dsmloop_module name)
  cmake_parse_arguments(M "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/${name}/*.cpp)
  if(srcs)
    add_library(dsmloop_${name} STATIC ${srcs})
  else()
    add_library(dsmloop_${name} INTERFACE)
  endif()
  set(deps "")
  foreach(d ${M_DEPS})
    if(TARGET dsmloop_${d})
      list(APPEND deps dsmloop_${d})
    else()
      list(APPEND deps ${d})
    endif()
  endforeach()
  if(srcs)
    target_include_directories(dsmloop_${name} PUBLIC ${PROJECT_SOURCE_DIR}/include)
    target_link_libraries(dsmloop_${name} PUBLIC ${deps})
  else()
    target_include_directories(dsmloop_${name} INTERFACE ${PROJECT_SOURCE_DIR}/include)
    target_link_libraries(dsmloop_${name} INTERFACE ${deps})
  endif()
  set(DSMLOOP_MODULES ${DSMLOOP_MODULES} ${name} PARENT_SCOPE)
endfunction()

set(OPENCV_LIBS opencv_core opencv_imgproc opencv_imgcodecs opencv_features2d opencv_calib3d opencv_video opencv_videoio)

dsmloop_module(util     DEPS fmt::fmt spdlog::spdlog yaml-cpp nlohmann_json::nlohmann_json Threads::Threads)
dsmloop_module(geometry DEPS util Eigen3::Eigen Ceres::ceres)
dsmloop_module(io       DEPS util geometry ${OPENCV_LIBS} ZLIB::ZLIB Threads::Threads)
dsmloop_module(image    DEPS util io ${OPENCV_LIBS})
dsmloop_module(eval     DEPS util geometry io)
dsmloop_module(synth    DEPS util geometry io ${OPENCV_LIBS} TBB::tbb)
dsmloop_module(place    DEPS util geometry ${OPENCV_LIBS} TBB::tbb)
dsmloop_module(mapping  DEPS util geometry io image Ceres::ceres TBB::tbb)
dsmloop_module(frontend DEPS util geometry io image place mapping)
dsmloop_module(loop     DEPS util geometry place mapping frontend Ceres::ceres)
dsmloop_module(system   DEPS util geometry io image frontend mapping place loop eval TBB::tbb)
dsmloop_module(bench    DEPS util io eval)  # benchmark harness: suites, runs, reports (nothing depends on it but the app)
# The viewer (docs/view.md): scene files, the page (three.js from Debian's libjs-three, inlined at
# run time) and its localhost server (cpp-httplib). The page's own HTML and script are compiled in.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
dsmloop_module(view     DEPS util geometry io eval system PkgConfig::HTTPLIB)
file(READ ${PROJECT_SOURCE_DIR}/src/view/assets/viewer.html DSMLOOP_VIEWER_HTML)
file(READ ${PROJECT_SOURCE_DIR}/src/view/assets/viewer.js DSMLOOP_VIEWER_JS)
configure_file(${PROJECT_SOURCE_DIR}/src/view/assets/view_assets.cpp.in ${PROJECT_BINARY_DIR}/generated/view_assets.cpp @ONLY)
target_sources(dsmloop_view PRIVATE ${PROJECT_BINARY_DIR}/generated/view_assets.cpp)
target_include_directories(dsmloop_view PRIVATE ${PROJECT_SOURCE_DIR}/src/view)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${PROJECT_SOURCE_DIR}/src/view/assets/viewer.html ${PROJECT_SOURCE_DIR}/src/view/assets/viewer.js)

add_library(dsmloop INTERFACE)
foreach(m ${DSMLOOP_MODULES})
  target_link_libraries(dsmloop INTERFACE dsmloop_${m})
endforeach()

# The fuzz entry points (fuzz/fuzz_targets.h): linked into the libFuzzer binaries (DSMLOOP_FUZZ)
# and into test_fuzz, which replays the kept corpus fuzz/corpus/<target>/.
if(DSMLOOP_BUILD_TESTS OR DSMLOOP_FUZZ)
  add_library(dsmloop_fuzz_targets STATIC ${PROJECT_SOURCE_DIR}/fuzz/fuzz_targets.cpp)
  target_include_directories(dsmloop_fuzz_targets PUBLIC ${PROJECT_SOURCE_DIR}/fuzz)
  target_link_libraries(dsmloop_fuzz_targets PUBLIC dsmloop_io dsmloop_place dsmloop_system)
endif()
if(DSMLOOP_FUZZ)
  # fuzz_<target>: one binary per entry point (name:function).
  foreach(t calib_yaml:calibYaml calib_kitti:calibKitti camera_txt:cameraTxt traj_tum:trajTum
            traj_euroc:trajEuroc traj_kitti:trajKitti vocab:vocabulary zip:zip config:config image:image
            map_file:mapFile)
    string(REPLACE ":" ";" tf ${t})
    list(GET tf 0 name)
    list(GET tf 1 fn)
    add_executable(fuzz_${name} ${PROJECT_SOURCE_DIR}/fuzz/fuzz_main.cpp)
    target_compile_definitions(fuzz_${name} PRIVATE DSMLOOP_FUZZ_FN=${fn})
    target_link_libraries(fuzz_${name} PRIVATE dsmloop_fuzz_targets)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    set_target_properties(fuzz_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  endforeach()
  # The starting inputs of every target (fuzz/make_seeds.cpp).
  add_executable(fuzz_make_seeds ${PROJECT_SOURCE_DIR}/fuzz/make_seeds.cpp)
  target_link_libraries(fuzz_make_seeds PRIVATE dsmloop_fuzz_targets ZLIB::ZLIB)
  set_target_properties(fuzz_make_seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endif()

# The command-line program: apps/dsmloop.cpp + one apps/cmd_<name>.cpp per subcommand.
file(GLOB APP_SRCS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/*.cpp)
add_executable(dsmloop_app ${APP_SRCS})
set_target_properties(dsmloop_app PROPERTIES OUTPUT_NAME dsmloop RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
target_link_libraries(dsmloop_app PRIVATE dsmloop CLI11::CLI11)
target_compile_definitions(dsmloop_app PRIVATE DSMLOOP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(DSMLOOP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # tests/<module>/*_test.cpp -> one executable test_<module>
  # Per-test timeout in seconds (scripts/sanitize.sh raises it: sanitized tests run 2-10x slower).
  set(DSMLOOP_TEST_TIMEOUT 600 CACHE STRING "ctest TIMEOUT of each test, in seconds")
  foreach(m ${DSMLOOP_MODULES} app)
    file(GLOB tsrcs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/${m}/*_test.cpp)
    if(tsrcs)
      add_executable(test_${m} ${tsrcs})
      set_target_properties(test_${m} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
      if(m STREQUAL "app" OR m STREQUAL "system")
        target_link_libraries(test_${m} PRIVATE dsmloop GTest::gtest_main)
        if(m STREQUAL "app")
          add_dependencies(test_${m} dsmloop_app)
        endif()
      else()
        target_link_libraries(test_${m} PRIVATE dsmloop_${m} GTest::gtest_main GTest::gmock)
      endif()
      if(m STREQUAL "frontend" OR m STREQUAL "mapping" OR m STREQUAL "image" OR m STREQUAL "loop")
        target_link_libraries(test_${m} PRIVATE dsmloop_synth)
      endif()
      target_compile_definitions(test_${m} PRIVATE
        DSMLOOP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
        DSMLOOP_BINARY="${PROJECT_BINARY_DIR}/bin/dsmloop"
        DSMLOOP_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")
      gtest_discover_tests(test_${m} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DSMLOOP_TEST_TIMEOUT})
    endif()
  endforeach()
  # tests/fuzz: the fuzz entry points on every file of fuzz/corpus/<target>/ (no fuzzer needed).
  add_executable(test_fuzz ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus_replay_test.cpp)
  set_target_properties(test_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  target_link_libraries(test_fuzz PRIVATE dsmloop_fuzz_targets GTest::gtest_main)
  target_compile_definitions(test_fuzz PRIVATE DSMLOOP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(test_fuzz DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DSMLOOP_TEST_TIMEOUT})
endif()

if(DSMLOOP_BUILD_BENCH)
  file(GLOB BENCH_SRCS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bench/*_bench.cpp)
  foreach(b ${BENCH_SRCS})
    get_filename_component(bn ${b} NAME_WE)
    add_executable(${bn} ${b})
    set_target_properties(${bn} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
    target_link_libraries(${bn} PRIVATE dsmloop)
  endforeach()
endif()
