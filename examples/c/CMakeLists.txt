# The C API examples: closed_loop.cpp (C++17) and c_smoke.c (C99) against libmptrack_c.
#
#   cargo build -p mptrack-c
#   cmake -S examples/c -B target/c-api/plain -DMPTRACK_LIB_DIR=$PWD/target/debug
#   cmake --build target/c-api/plain && ctest --test-dir target/c-api/plain
#
# MPTRACK_LIB_DIR holds libmptrack_c.so and libmptrack_c.a (cargo's target/debug or
# target/release); MPTRACK_STATIC=ON links the static library. Sanitizers go in the usual
# CMAKE_<LANG>_FLAGS (scripts/c_api_test.sh).
cmake_minimum_required(VERSION 3.16)
project(mptrack_c_examples LANGUAGES C CXX)

get_filename_component(MPTRACK_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(MPTRACK_LIB_DIR "${MPTRACK_ROOT}/target/debug" CACHE PATH
    "Directory of libmptrack_c.so / libmptrack_c.a")
set(MPTRACK_INCLUDE_DIR "${MPTRACK_ROOT}/crates/mptrack-c/include" CACHE PATH
    "Directory of mptrack.h")
option(MPTRACK_STATIC "Link libmptrack_c.a instead of libmptrack_c.so" OFF)

if(MPTRACK_STATIC)
    add_library(mptrack STATIC IMPORTED)
    set_target_properties(mptrack PROPERTIES
        IMPORTED_LOCATION "${MPTRACK_LIB_DIR}/libmptrack_c.a")
    # What the Rust standard library needs from the system when linked statically
    # (`rustc --print native-static-libs` on Linux: -lgcc_s -lutil -lrt -lpthread -lm -ldl -lc).
    find_package(Threads REQUIRED)
    set_property(TARGET mptrack PROPERTY
        INTERFACE_LINK_LIBRARIES Threads::Threads ${CMAKE_DL_LIBS} m rt)
else()
    add_library(mptrack SHARED IMPORTED)
    # Cargo's cdylib has no SONAME: link it by name, and find it through the build RPATH.
    set_target_properties(mptrack PROPERTIES
        IMPORTED_LOCATION "${MPTRACK_LIB_DIR}/libmptrack_c.so"
        IMPORTED_NO_SONAME TRUE)
    set(CMAKE_BUILD_RPATH "${MPTRACK_LIB_DIR}")
endif()
set_property(TARGET mptrack PROPERTY INTERFACE_INCLUDE_DIRECTORIES "${MPTRACK_INCLUDE_DIR}")

add_executable(closed_loop closed_loop.cpp)
set_target_properties(closed_loop PROPERTIES
    CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
target_compile_options(closed_loop PRIVATE -Wall -Wextra -Wpedantic -Werror)
target_link_libraries(closed_loop PRIVATE mptrack)

add_executable(c_smoke c_smoke.c)
set_target_properties(c_smoke PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_smoke PRIVATE -Wall -Wextra -Wpedantic -Werror)
target_link_libraries(c_smoke PRIVATE mptrack m)

enable_testing()
add_test(NAME closed_loop_inline COMMAND closed_loop)
add_test(NAME closed_loop_scenario COMMAND closed_loop "${MPTRACK_ROOT}/scenarios/lane_change.toml")
add_test(NAME c_smoke COMMAND c_smoke)
