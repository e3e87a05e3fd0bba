#!/usr/bin/env bash
# The C API's test: builds crates/mptrack-c (debug), then configures, builds and runs the
# CMake examples in examples/c (closed_loop.cpp in C++17, c_smoke.c in C99) three times:
#
#   1. plain, against the shared library libmptrack_c.so
#   2. AddressSanitizer (+ LeakSanitizer: detect_leaks=1), against libmptrack_c.a
#   3. UndefinedBehaviorSanitizer (-fno-sanitize-recover=all), against libmptrack_c.a
#
# The sanitizers instrument the C and C++ code; the Rust library is not instrumented, but
# ASan's allocator and LeakSanitizer see every allocation it makes (Rust uses malloc), so a
# controller that is not freed is reported. Build dirs: $CARGO_TARGET_DIR/c-api/<variant>.
# CMake is installed with apt-get when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}

if ! command -v cmake >/dev/null; then
    echo "cmake not found: installing it with apt-get"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq cmake
fi

echo "-- cargo build -p mptrack-c"
cargo build -p mptrack-c
LIB=$TARGET/debug

# variant, static library?, C and C++ flags
run() {
    local name=$1 static=$2 flags=$3
    local dir=$TARGET/c-api/$name
    echo "-- $name: cmake in $dir (MPTRACK_STATIC=$static${flags:+, flags: $flags})"
    cmake -S examples/c -B "$dir" -DCMAKE_BUILD_TYPE=Debug -DMPTRACK_LIB_DIR="$LIB" \
        -DMPTRACK_STATIC="$static" -DCMAKE_C_FLAGS="$flags" -DCMAKE_CXX_FLAGS="$flags" \
        -DCMAKE_EXE_LINKER_FLAGS="$flags" >/dev/null
    cmake --build "$dir" -j 2 >/dev/null
    ctest --test-dir "$dir" --output-on-failure
}

run plain OFF ""
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1 \
    run asan ON "-fsanitize=address -fno-omit-frame-pointer -g"
UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    run ubsan ON "-fsanitize=undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g"
echo "-- C API: all variants passed"
