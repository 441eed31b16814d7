cmake_minimum_required(VERSION 3.26)
project(raycast_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)
find_package(Threads REQUIRED)

option(RAYCAST_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)

file(GLOB RAYCAST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/raycast_core/cpp/*.cpp")
nanobind_add_module(_core NB_STATIC ${RAYCAST_SOURCES})
target_include_directories(_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/raycast_core/cpp")
target_link_libraries(_core PRIVATE Threads::Threads)
# No -ffast-math: the robust tests depend on IEEE semantics (NaN checks, exact rounding bounds).
target_compile_options(_core PRIVATE -O3 -fno-fast-math -ffp-contract=off)
if(RAYCAST_SANITIZE)
  target_compile_options(_core PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer -O1)
  target_link_options(_core PRIVATE -fsanitize=address,undefined)
endif()
install(TARGETS _core LIBRARY DESTINATION raycast_core)
