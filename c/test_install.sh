#!/bin/sh
# `make install` into a temporary prefix, then build c/example.c against the installed
# library through pkg-config (shared and static) and through CMake's find_package
# (delaycomp::delaycomp), and run each program. A tool that is absent is skipped, said.
set -eu
here=$(cd "$(dirname "$0")/.." && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
prefix="$tmp/prefix"
make -s -C "$here" install PREFIX="$prefix" > "$tmp/install.log"
for f in lib/libdelaycomp.a lib/libdelaycomp.so include/delaycomp.h lib/pkgconfig/delaycomp.pc \
         lib/cmake/delaycomp/delaycompConfig.cmake lib/cmake/delaycomp/delaycompConfigVersion.cmake; do
    test -f "$prefix/$f" || { echo "test-install: $f not installed" >&2; exit 1; }
done
cc=${CC:-cc}
expected=$("$here/c/build/example" 2>/dev/null || true)
check() {  # name, program: runs it, compares with the in-tree example's output when built
    out=$("$2")
    if [ -n "$expected" ] && [ "$out" != "$expected" ]; then
        echo "test-install: $1: output differs from c/build/example" >&2; exit 1
    fi
    echo "test-install: $1: ok"
}
if command -v pkg-config > /dev/null; then
    export PKG_CONFIG_PATH="$prefix/lib/pkgconfig"
    pkg-config --exists delaycomp
    # shared
    $cc -O2 -Wall $(pkg-config --cflags delaycomp) "$here/c/example.c" $(pkg-config --libs delaycomp) \
        -Wl,-rpath,"$prefix/lib" -lm -o "$tmp/example-pc-shared"
    check "pkg-config, shared" "$tmp/example-pc-shared"
    # static
    $cc -O2 -Wall $(pkg-config --cflags delaycomp) "$here/c/example.c" "$prefix/lib/libdelaycomp.a" \
        $(pkg-config --libs-only-other --static delaycomp) -lm -lpthread -ldl -o "$tmp/example-pc-static"
    check "pkg-config, static" "$tmp/example-pc-static"
else
    echo "test-install: pkg-config not found: skipped the pkg-config build"
fi
if command -v cmake > /dev/null; then
    mkdir -p "$tmp/cm"
    cat > "$tmp/cm/CMakeLists.txt" <<CM
cmake_minimum_required(VERSION 3.10)
project(delaycomp_example C)
find_package(delaycomp 0.1 REQUIRED)
add_executable(example_shared "$here/c/example.c")
target_link_libraries(example_shared PRIVATE delaycomp::delaycomp m)
set_target_properties(example_shared PROPERTIES BUILD_RPATH "$prefix/lib")
add_executable(example_static "$here/c/example.c")
target_link_libraries(example_static PRIVATE delaycomp::delaycomp_static m)
CM
    cmake -S "$tmp/cm" -B "$tmp/cm/build" -DCMAKE_PREFIX_PATH="$prefix" > "$tmp/cmake.log" 2>&1 \
        || { cat "$tmp/cmake.log" >&2; exit 1; }
    cmake --build "$tmp/cm/build" > "$tmp/build.log" 2>&1 || { cat "$tmp/build.log" >&2; exit 1; }
    check "CMake delaycomp::delaycomp (shared)" "$tmp/cm/build/example_shared"
    check "CMake delaycomp::delaycomp_static" "$tmp/cm/build/example_static"
else
    echo "test-install: cmake not found: skipped the CMake build"
fi
