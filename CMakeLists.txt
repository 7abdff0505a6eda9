# fusedep: deposition policies for fused multi-material printing.
cmake_minimum_required(VERSION 3.25)
project(fusedep VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(FUSEDEP_NATIVE "Optimise for the building machine's CPU (-march=native)" ON)
option(FUSEDEP_WERROR "Treat warnings as errors" ON)
option(FUSEDEP_TESTS "Build the GoogleTest suite" ON)
option(FUSEDEP_BENCH "Build the Google Benchmark programs" ON)
option(FUSEDEP_LEARN "Build the learning layer (LibTorch) and the learned controller" ON)
option(FUSEDEP_FUZZ "Build the libFuzzer harnesses of fuzz/ (clang; ASan and UBSan everywhere)" OFF)

find_package(PkgConfig REQUIRED)
find_package(OpenMP REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tinyobjloader REQUIRED)  # OBJ + MTL for paint's mesh colour source
# calib: ArUco markers and homography (OpenCV with contrib), robust least squares (Ceres).
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d aruco)
# Debian's Ceres target names ATLAS's libf77blas and libatlas beside the system's libblas, and its
# SuiteSparse dependencies look for BLAS with CMake's FindBLAS, which prefers ATLAS
# (libatlas-base-dev comes with libceres-dev). Linked first, ATLAS then supplies the BLAS of the
# whole program, LibTorch's included, instead of the OpenBLAS that scripts/install-deps.sh
# installs behind libblas.so.3: `fusedep train` trained a different policy than the same
# configuration in bench_learn_train. Ceres needs only the standard BLAS and LAPACK symbols,
# which the system's libblas and liblapack provide ("Generic").
set(BLA_VENDOR Generic)
find_package(Ceres REQUIRED)
get_target_property(_ceres_links Ceres::ceres INTERFACE_LINK_LIBRARIES)
list(FILTER _ceres_links EXCLUDE REGEX "/lib(f77blas|atlas)\\.so$")
set_target_properties(Ceres::ceres PROPERTIES INTERFACE_LINK_LIBRARIES "${_ceres_links}")
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)

# -Wno-restrict: GCC 12 reports false positives inside libstdc++ string code (GCC bug 105329).
add_compile_options(-Wall -Wextra -Wpedantic -Wshadow)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-Wno-restrict)
endif()
if(FUSEDEP_WERROR)
  add_compile_options(-Werror)
endif()
if(FUSEDEP_NATIVE)
  add_compile_options(-march=native)
endif()

if(FUSEDEP_FUZZ)
  set(FUSEDEP_LEARN OFF)  # see the harnesses below
  # Every layer is instrumented (coverage for libFuzzer, ASan, UBSan that aborts on the first
  # report), so a harness finds memory and undefined-behaviour bugs anywhere a loader reaches.
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "FUSEDEP_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

configure_file(src/util/version.h.in ${CMAKE_BINARY_DIR}/generated/fusedep/version.h @ONLY)

# Each folder under src/ is one library layer; a layer depends only on the layers before it.
set(FUSEDEP_LAYERS util image color print control eval learn paint calib run)
set(FUSEDEP_LIBS "")
foreach(layer IN LISTS FUSEDEP_LAYERS)
  file(GLOB layer_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/${layer}/*.cpp)
  if(NOT layer_sources OR (layer STREQUAL "learn" AND NOT FUSEDEP_LEARN))
    continue()
  endif()
  add_library(fusedep_${layer} STATIC ${layer_sources})
  target_include_directories(fusedep_${layer} PUBLIC ${CMAKE_SOURCE_DIR}/src ${CMAKE_BINARY_DIR}/generated)
  target_link_libraries(fusedep_${layer} PUBLIC ${FUSEDEP_LIBS} OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json fmt::fmt)
  if(layer STREQUAL "learn")
    set(FUSEDEP_HAS_LEARN ON)  # a leaf: eval and the tests do not need LibTorch; the CLI does
  else()
    list(APPEND FUSEDEP_LIBS fusedep_${layer})
  endif()
endforeach()
target_link_libraries(fusedep_image PUBLIC PkgConfig::STB)
target_link_libraries(fusedep_paint PUBLIC tinyobjloader::tinyobjloader)
# The calibration layer: OpenCV (ArUco markers, homography, image warps) for the nozzle plate,
# Ceres for the robust least-squares fits of the nozzle and the materials.
target_link_libraries(fusedep_calib PUBLIC ${OpenCV_LIBS} Ceres::ceres)
# The learning layer is the only one that uses LibTorch (Debian's libtorch-dev, with OpenBLAS).
if(TARGET fusedep_learn)
  find_package(Torch REQUIRED)
  target_link_libraries(fusedep_learn PUBLIC ${TORCH_LIBRARIES})
endif()
# Every test links the layers without LibTorch; tests named learn_*_test.cpp also link learn.
set(FUSEDEP_CORE_LIBS ${FUSEDEP_LIBS})
target_compile_definitions(fusedep_util PRIVATE FUSEDEP_DATA_DIR="${CMAKE_SOURCE_DIR}/data")

file(GLOB cli_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/cli/*.cpp)
add_executable(fusedep ${cli_sources})
target_link_libraries(fusedep PRIVATE ${FUSEDEP_LIBS} CLI11::CLI11)
if(FUSEDEP_HAS_LEARN)
  # The whole layer: its planners register themselves from static initialisers (learned_planner.cpp)
  # that nothing else references, which a plain static link would drop.
  target_link_libraries(fusedep PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,fusedep_learn>")
  target_compile_definitions(fusedep PRIVATE FUSEDEP_HAS_LEARN=1)
endif()

if(FUSEDEP_FUZZ)
  # One harness per loader (fuzz/README.md); `make fuzz` and `make fuzz-smoke` run them.
  # LibTorch's headers do not build with clang in C++20, so the learning layer's loaders (policy,
  # configuration, checkpoints: none uses LibTorch) are built here without the files that train.
  # A source is left out when it or its header includes a LibTorch header.
  file(GLOB learn_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/learn/*.cpp)
  set(learn_core "")
  foreach(src IN LISTS learn_sources)
    string(REGEX REPLACE "\\.cpp$" ".h" header ${src})
    set(torch_includes "")
    foreach(file IN ITEMS ${src} ${header})
      if(EXISTS ${file})
        file(STRINGS ${file} found REGEX "#include <torch/")
        list(APPEND torch_includes ${found})
      endif()
    endforeach()
    if(NOT torch_includes)
      list(APPEND learn_core ${src})
    endif()
  endforeach()
  add_library(fusedep_learn_core STATIC ${learn_core})
  target_include_directories(fusedep_learn_core PUBLIC ${CMAKE_SOURCE_DIR}/src)
  target_link_libraries(fusedep_learn_core PUBLIC ${FUSEDEP_LIBS})
  file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/fuzz/fuzz_*.cpp)
  add_custom_target(fuzzers)
  foreach(src IN LISTS fuzz_sources)
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR})
    target_link_libraries(${name} PRIVATE fusedep_learn_core ${FUSEDEP_LIBS} -fsanitize=fuzzer)
    add_dependencies(fuzzers ${name})
  endforeach()
endif()

if(FUSEDEP_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(LCMS2 REQUIRED IMPORTED_TARGET lcms2)
  include(GoogleTest)
  file(GLOB_RECURSE test_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/*_test.cpp)
  file(GLOB test_support CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/support/*.cpp)
  # Shared test helpers (tests/support/*.cpp, headers beside them) and the paths tests need.
  add_library(fusedep_test_support INTERFACE)
  if(test_support)
    add_library(fusedep_test_support_impl STATIC ${test_support})
    target_include_directories(fusedep_test_support_impl PUBLIC ${CMAKE_SOURCE_DIR}/tests)
    target_link_libraries(fusedep_test_support_impl PUBLIC ${FUSEDEP_CORE_LIBS} GTest::gtest)
    target_link_libraries(fusedep_test_support INTERFACE fusedep_test_support_impl)
  endif()
  target_include_directories(fusedep_test_support INTERFACE ${CMAKE_SOURCE_DIR}/tests)
  target_link_libraries(fusedep_test_support INTERFACE ${FUSEDEP_CORE_LIBS} GTest::gtest)
  target_compile_definitions(fusedep_test_support INTERFACE
    FUSEDEP_SOURCE_DIR="${CMAKE_SOURCE_DIR}" FUSEDEP_BINARY="$<TARGET_FILE:fusedep>")
  foreach(src IN LISTS test_sources)
    get_filename_component(name ${src} NAME_WE)
    if(name MATCHES "^learn_" AND NOT FUSEDEP_HAS_LEARN)
      continue()
    endif()
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE fusedep_test_support GTest::gtest_main PkgConfig::LCMS2)
    if(name MATCHES "^learn_" AND TARGET fusedep_learn)
      target_link_libraries(${name} PRIVATE fusedep_learn)
    endif()
    add_dependencies(${name} fusedep)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
  endforeach()
endif()

if(FUSEDEP_TESTS)
  # The include rules of the layers (docs/architecture.md).
  add_test(NAME layer_includes
           COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}/src -P
                   ${CMAKE_SOURCE_DIR}/tests/layer_includes.cmake)
endif()

if(FUSEDEP_BENCH)
  find_package(benchmark REQUIRED)
  file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/*.cpp)
  foreach(src IN LISTS bench_sources)
    get_filename_component(name ${src} NAME_WE)
    if(name MATCHES "^bench_learn" AND NOT FUSEDEP_HAS_LEARN)
      continue()
    endif()
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE ${FUSEDEP_LIBS} benchmark::benchmark)
    if(name MATCHES "^bench_learn" AND FUSEDEP_HAS_LEARN)
      target_link_libraries(${name} PRIVATE fusedep_learn)
    endif()
  endforeach()
endif()
