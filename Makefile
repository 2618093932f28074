# delaycomp: every target sets up what it needs on a fresh machine (a virtual
# environment in .venv with the package built from source by maturin).
#   make demo    the main job on built-in defaults (no external data)
#   make test    the whole test suite: cargo test, the C cross-check, pytest
#   make bench   all benchmarks (bench/*.py); BENCH_ARGS=--quick for a short run
#   make fuzz    the recovery fuzz campaign of every runtime kind (>= 10^7 samples
#                per kind, about 2 minutes; FUZZ_ARGS="--samples 1e8" for more);
#                `make test` runs its short version (core/tests/fuzz_recovery.rs)
#   make wheel   an abi3 wheel (CPython >= 3.10) into dist/ with maturin: `pip install dist/*.whl`
#                needs no Rust toolchain
#   make install PREFIX=DIR   the C library (static and shared), header, pkg-config file
#                (delaycomp.pc) and CMake package (delaycompConfig.cmake, target delaycomp::delaycomp)

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
RUST_SOURCES := $(wildcard core/src/*.rs) core/Cargo.toml pyproject.toml
CFLAGS ?= -O2 -Wall -Wextra -std=c11
# The C libraries have their own target directory: maturin builds the Python extension
# (also a cdylib named libdelaycomp.so) into core/target/release.
CLIB   := core/target/c/release/libdelaycomp.a
CSHLIB := core/target/c/release/libdelaycomp.so
PREFIX ?= /usr/local
LIBDIR ?= $(PREFIX)/lib
INCLUDEDIR ?= $(PREFIX)/include
WHEEL_DIR ?= dist
PIP_FLAGS ?=
CVERSION := $(shell sed -n 's/^version = "\(.*\)"/\1/p' core/Cargo.toml)

.PHONY: all demo test test-rust test-c test-python bench c-example clean venv fuzz wheel install test-install

all: test

$(STAMP): $(RUST_SOURCES)
	@echo "==> [1/3] virtual environment $(VENV)"
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@echo "==> [2/3] pip"
	$(BIN)/python -m pip install -q --upgrade pip
	@echo "==> [3/3] dependencies, then the Rust core built by maturin (cargo --release: 1.5-3 min on 2 cores;"
	@echo "          make ... PIP_FLAGS=-v shows cargo's progress)"
	$(BIN)/python -m pip install --progress-bar on $(PIP_FLAGS) -e ".[all]"
	@echo "==> $(VENV) ready"
	@touch $@

venv: $(STAMP)

demo: $(STAMP)
	@echo "==> delaycomp demo (about 1-2 minutes on 2 cores; writes demo-out/)"
	$(BIN)/delaycomp demo

test: test-rust test-c test-python

test-rust:
	cd core && cargo test --quiet

$(CLIB) $(CSHLIB): $(RUST_SOURCES)
	cd core && cargo build --release --quiet --target-dir target/c

c/build/crosscheck: c/crosscheck.c core/include/delaycomp.h $(CLIB)
	@mkdir -p c/build
	$(CC) $(CFLAGS) -Icore/include c/crosscheck.c $(CLIB) -lm -lpthread -ldl -o $@

c/build/example: c/example.c core/include/delaycomp.h $(CLIB)
	@mkdir -p c/build
	$(CC) $(CFLAGS) -Icore/include c/example.c $(CLIB) -lm -lpthread -ldl -o $@

test-c: c/build/crosscheck c/build/example c/build/pose_example test-install
	c/build/crosscheck testdata/vectors
	c/build/example > /dev/null
	c/build/pose_example > /dev/null

c/build/pose_example: c/pose_example.c core/include/delaycomp.h $(CLIB)
	@mkdir -p c/build
	$(CC) $(CFLAGS) -Icore/include c/pose_example.c $(CLIB) -lm -lpthread -ldl -o $@

c-example: c/build/example
	c/build/example

test-python: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python bench/run_all.py $(BENCH_ARGS)

fuzz:
	cd core && cargo run --release --quiet --example fuzz -- $(FUZZ_ARGS)

clean:
	rm -rf $(VENV) core/target c/build demo-out $(WHEEL_DIR)

# An abi3 wheel: one file for every CPython >= 3.10 on this platform; installing it
# compiles nothing (docs/install.md).
wheel:
	@echo "==> building an abi3 wheel into $(WHEEL_DIR)/ with maturin (cargo --release: 1.5-3 min on 2 cores)"
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@test -x $(BIN)/maturin || $(BIN)/python -m pip install -q "maturin>=1.5,<2"
	$(BIN)/maturin build --release --out $(WHEEL_DIR)
	@ls -1 $(WHEEL_DIR)/*.whl

# The C library for C/C++ users: make install PREFIX=$$HOME/.local (DESTDIR for staging).
install: $(CLIB) $(CSHLIB)
	install -d $(DESTDIR)$(LIBDIR)/pkgconfig $(DESTDIR)$(LIBDIR)/cmake/delaycomp $(DESTDIR)$(INCLUDEDIR)
	install -m 644 $(CLIB) $(DESTDIR)$(LIBDIR)/libdelaycomp.a
	install -m 755 $(CSHLIB) $(DESTDIR)$(LIBDIR)/libdelaycomp.so
	install -m 644 core/include/delaycomp.h $(DESTDIR)$(INCLUDEDIR)/delaycomp.h
	sed -e 's|@PREFIX@|$(PREFIX)|g' -e 's|@LIBDIR@|$(LIBDIR)|g' -e 's|@INCLUDEDIR@|$(INCLUDEDIR)|g' \
	    -e 's|@VERSION@|$(CVERSION)|g' \
	    c/delaycomp.pc.in > $(DESTDIR)$(LIBDIR)/pkgconfig/delaycomp.pc
	sed -e 's|@VERSION@|$(CVERSION)|g' \
	    c/delaycompConfigVersion.cmake.in > $(DESTDIR)$(LIBDIR)/cmake/delaycomp/delaycompConfigVersion.cmake
	install -m 644 c/delaycompConfig.cmake $(DESTDIR)$(LIBDIR)/cmake/delaycomp/delaycompConfig.cmake
	@echo "==> installed delaycomp into $(DESTDIR)$(PREFIX) (pkg-config delaycomp; CMake find_package(delaycomp))"

# Installs into a temporary prefix and builds c/example.c against it through pkg-config and
# through CMake, static and shared (skips a tool that is absent).
test-install: $(CLIB) $(CSHLIB)
	c/test_install.sh
