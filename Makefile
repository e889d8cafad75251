SHELL := /bin/bash
# SATF Hair: `make demo` and `make test` do all set-up themselves on a fresh machine.
PYTHON311 ?= python3.11
VENV      := .venv
PY        := $(VENV)/bin/python
DEPS      := $(VENV)/.deps-stamp
NATIVE    := $(VENV)/.native-stamp
PKG       := $(VENV)/.pkg-stamp
# The native library: one wheel a platform, all built here by native/build.py with Zig's clang
# (this machine's is linux-x64; `make wheels` makes every platform's, `make platforms` checks them).
NATIVE_VERSION := 0.2.0
WHEEL     := wheels/satf_hair_native-$(NATIVE_VERSION)-py3-none-manylinux_2_17_x86_64.whl
WHEELS    := $(WHEEL) $(addprefix wheels/satf_hair_native-$(NATIVE_VERSION)-py3-none-, \
               manylinux_2_17_aarch64.whl win_amd64.whl macosx_11_0_arm64.whl macosx_10_13_x86_64.whl)
NATIVE_SRC := $(wildcard native/src/*.c native/src/*.h native/satf_hair_native/*.py) native/build.py
CFLAGS_C  := -std=c11 -Wall -Wextra -Werror -g -ffp-contract=off
BENCH     ?=

.PHONY: demo test check bench study setup native wheels platforms emulators ctest ctest-asan fuzz-smoke fuzz clang lint \
        format pytest extension clean

demo: $(PKG)
	$(PY) -m satf_hair demo --output out
	mkdir -p docs && $(PY) -c "import OpenImageIO as o; b = o.ImageBuf('out/demo.png'); \
	  s = b.spec(); o.ImageBufAlgo.resize(b, roi=o.ROI(0, s.width // 2, 0, s.height // 2, 0, 1, 0, 3)).write('docs/demo.png')"

test: $(NATIVE) ctest ctest-asan platforms fuzz-smoke lint pytest

# The quick loop for contributors (under two minutes here once set up): ruff, the plain C suite, the
# tests that need no Blender, and a smoke of the bpy tier. `make test` stays the gate.
SMOKE := tests/test_world_bpy.py tests/test_import_groom.py tests/test_batch.py
check: $(PKG) lint ctest
	$(PY) -m pytest -m "not bpy" --deselect tests/test_platform.py
	$(PY) -m pytest -m bpy $(SMOKE)

bench: $(PKG)
	$(PY) bench/run.py $(BENCH)

setup: $(PKG)

# what accuracy costs in time: bench/results/study.{json,csv,png} (several minutes)
study: $(PKG)
	$(PY) bench/run.py study

# `python -m satf_hair` from the venv: the repository (the extension) as the package
# satf_hair, through a link in build/pkg that a .pth file puts on the venv's path.
$(PKG): $(NATIVE)
	mkdir -p build/pkg
	ln -sfn $(CURDIR) build/pkg/satf_hair
	echo $(CURDIR)/build/pkg > $$($(PY) -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/satf_hair_repo.pth
	touch $@

$(DEPS): requirements-dev.txt
	test -x $(PY) || $(PYTHON311) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements-dev.txt
	touch $@

$(WHEEL): $(NATIVE_SRC) $(DEPS)
	$(PY) native/build.py wheel linux-x64 --out wheels

# every other platform's wheel (the extension zips need them all)
$(filter-out $(WHEEL),$(WHEELS)) &: $(NATIVE_SRC) $(DEPS)
	$(PY) native/build.py wheel linux-arm64 windows-x64 macos-arm64 macos-x64 --out wheels

wheels: $(WHEELS)

$(NATIVE): $(WHEEL)
	$(PY) -m pip uninstall -q -y satf_hair_native 2>/dev/null || true
	$(PY) -m pip install -q --disable-pip-version-check --force-reinstall --no-deps $(WHEEL)
	touch $@

native: $(NATIVE)

# Wine and qemu-user, from Debian, for the C suite built for Windows and linux-arm64.
emulators:
	test -x /usr/lib/wine/wine64 -a -x /usr/bin/qemu-aarch64-static || \
	  (apt-get update -q && apt-get install -y -q --no-install-recommends wine64 qemu-user-static)

# Each platform's library: format, architecture, the binding's entry points
# (macOS's are built and read, not run); the C suite under Wine (windows-x64),
# qemu-user (linux-arm64) and natively (linux-x64, static musl): bench/results/platforms.json.
platforms: emulators $(DEPS)
	$(PY) native/build.py tests linux-x64 linux-arm64 windows-x64 --out build/platforms
	$(PY) native/build.py report --out build/platforms --json bench/results/platforms.json

build/ctest/test_hrirdb: native/tests/test_hrirdb.c $(NATIVE_SRC)
	mkdir -p $(@D)
	cc $(CFLAGS_C) -O3 native/src/*.c $< -lm -lpthread -o $@

build/ctest-asan/test_hrirdb: native/tests/test_hrirdb.c $(NATIVE_SRC)
	mkdir -p $(@D)
	cc $(CFLAGS_C) -O1 -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer \
	   native/src/*.c $< -lm -lpthread -o $@

ctest: build/ctest/test_hrirdb
	build/ctest/test_hrirdb

ctest-asan: build/ctest-asan/test_hrirdb
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 build/ctest-asan/test_hrirdb

# libFuzzer over the DB loader (and the look-ups behind it) and over the compositor's
# native frame and the on-line update, and atheris over the groom readers: a short run in `make test`, a long one
# in `make fuzz`. native/tests/fuzz_corpus, native/tests/fuzz_frame_corpus and
# tests/fuzz_groom_corpus hold the seeds and every input that ever crashed them
# (regress-*), all re-run each time (and by pytest, for the groom readers).
FUZZ_SECONDS ?= 20
FRAME_FUZZ_SECONDS ?= 10
UPDATE_FUZZ_SECONDS ?= 10
GROOM_FUZZ_SECONDS ?= 10

clang:
	command -v clang >/dev/null || (apt-get update -q && apt-get install -y -q clang)

build/fuzz/fuzz_load: native/tests/fuzz_load.c $(NATIVE_SRC) | clang
	mkdir -p $(@D)
	clang $(CFLAGS_C) -O1 -DHRIRDB_FUZZING -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	   native/src/*.c $< -lm -lpthread -o $@

build/fuzz/fuzz_frame: native/tests/fuzz_frame.c $(NATIVE_SRC) | clang
	mkdir -p $(@D)
	clang $(CFLAGS_C) -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	   native/src/*.c $< -lm -lpthread -o $@

build/fuzz/fuzz_update: native/tests/fuzz_update.c $(NATIVE_SRC) | clang
	mkdir -p $(@D)
	clang $(CFLAGS_C) -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	   native/src/*.c $< -lm -lpthread -o $@

fuzz-smoke fuzz: build/fuzz/fuzz_load build/fuzz/fuzz_frame build/fuzz/fuzz_update $(DEPS)
	rm -rf build/fuzz/corpus build/fuzz/frame-corpus build/fuzz/update-corpus build/fuzz/groom-corpus
	mkdir -p build/fuzz/corpus build/fuzz/frame-corpus build/fuzz/update-corpus build/fuzz/groom-corpus
	build/fuzz/fuzz_load -max_total_time=$(if $(filter fuzz,$@),600,$(FUZZ_SECONDS)) -max_len=4096 \
	   -print_final_stats=1 -artifact_prefix=build/fuzz/ build/fuzz/corpus native/tests/fuzz_corpus 2>&1 | \
	   grep -E "^(stat::number_of_executed_units|stat::new_units_added|==|SUMMARY|Done)" ; \
	   test $${PIPESTATUS[0]} -eq 0
	# the CPU compositor's frame over crafted meshes, cameras and lights
	build/fuzz/fuzz_frame -max_total_time=$(if $(filter fuzz,$@),600,$(FRAME_FUZZ_SECONDS)) -max_len=2048 \
	   -print_final_stats=1 -artifact_prefix=build/fuzz/frame- build/fuzz/frame-corpus native/tests/fuzz_frame_corpus 2>&1 | \
	   grep -E "^(stat::number_of_executed_units|stat::new_units_added|==|SUMMARY|Done)" ; \
	   test $${PIPESTATUS[0]} -eq 0
	# the on-line update over crafted layouts, neighbours, texels, views and shares
	build/fuzz/fuzz_update -max_total_time=$(if $(filter fuzz,$@),600,$(UPDATE_FUZZ_SECONDS)) -max_len=4096 \
	   -print_final_stats=1 -artifact_prefix=build/fuzz/update- build/fuzz/update-corpus native/tests/fuzz_update_corpus 2>&1 | \
	   grep -E "^(stat::number_of_executed_units|stat::new_units_added|==|SUMMARY|Done)" ; \
	   test $${PIPESTATUS[0]} -eq 0
	# atheris over the groom readers (.hair, .tfx); failures land in build/fuzz/groom-*
	$(PY) tests/fuzz_groom.py -max_total_time=$(if $(filter fuzz,$@),600,$(GROOM_FUZZ_SECONDS)) -max_len=4096 \
	   -rss_limit_mb=1024 -print_final_stats=1 -artifact_prefix=build/fuzz/groom- \
	   build/fuzz/groom-corpus tests/fuzz_groom_corpus 2>&1 | \
	   grep -E "^(stat::number_of_executed_units|stat::new_units_added|==|SUMMARY|Done)" ; \
	   test $${PIPESTATUS[0]} -eq 0

lint: $(DEPS)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(DEPS)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

# Blender 5.x's Python (3.13) with bpy 5.2.3: the Linux zip and wheel are installed there too
# (tests/test_addon.py, tests/test_db_file.py); skipped, and said, where this machine has no 3.13.
PY313_VERSION ?= 3.13.0
VENV313 := .venv313
$(VENV313)/.stamp:
	@if PYENV_VERSION=$(PY313_VERSION) python3.13 -c "" 2>/dev/null; then \
	  PYENV_VERSION=$(PY313_VERSION) python3.13 -m venv $(VENV313) && \
	  $(VENV313)/bin/pip install -q --disable-pip-version-check bpy==5.2.3 && touch $@; \
	else echo "no python3.13 on this machine: the bpy 5.2.3 install test will be skipped"; fi

# Blender 4.2's (the manifest's blender_version_min) Python module on this 3.11, with its numpy:
# the Linux zip installs, builds a DB and shells there too (tests/test_addon.py)
VENV42 := .venv42
$(VENV42)/.stamp:
	python3.11 -m venv $(VENV42) && \
	  $(VENV42)/bin/pip install -q --disable-pip-version-check bpy==4.2.0 numpy==1.26.4 && touch $@

pytest: $(PKG) $(WHEELS) $(VENV313)/.stamp $(VENV42)/.stamp
	$(PY) -m pytest

# The installable extension zip, made by Blender's own extension tool.
BLENDER_EXT = $(shell $(PY) -c "import importlib.util as u, pathlib as p; \
  d = p.Path(u.find_spec('bpy').origin).parent; print(next(d.glob('*/scripts/addons_core/bl_pkg/cli/blender_ext.py')))")

# One zip a platform, each with its platform's wheel alone (Blender's --split-platforms).
extension: $(NATIVE) $(WHEELS)
	$(PY) $(BLENDER_EXT) validate .
	rm -rf build/extension && mkdir -p build/extension
	$(PY) $(BLENDER_EXT) build --source-dir . --output-dir build/extension --split-platforms
	for z in build/extension/*.zip; do $(PY) $(BLENDER_EXT) validate "$$z" || exit 1; done

clean:
	rm -rf build wheels out native/build native/*.egg-info $(NATIVE) $(PKG)
