SHELL := /bin/bash
# SATF Hair: `make demo` and `make test` do all set-up themselves on a fresh machine.
PYTHON311 ?= python3.11
VENV      := .venv
PY        := $(VENV)/bin/python
DEPS      := $(VENV)/.deps-stamp
NATIVE    := $(VENV)/.native-stamp
PKG       := $(VENV)/.pkg-stamp
WHEEL     := wheels/satf_hair_native-0.1.0-cp311-abi3-linux_x86_64.whl
NATIVE_SRC := $(wildcard native/src/*.c native/src/*.h native/binding/*.c) native/setup.py native/pyproject.toml \
              native/satf_hair_native/__init__.py
CFLAGS_C  := -std=c11 -Wall -Wextra -Werror -g
BENCH     ?=

.PHONY: demo test bench study setup native ctest ctest-asan fuzz-smoke fuzz clang lint format pytest extension clean

demo: $(PKG)
	$(PY) -m satf_hair demo --output out

test: $(NATIVE) ctest ctest-asan fuzz-smoke lint pytest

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
	rm -rf native/build native/*.egg-info
	$(PY) -m pip wheel -q --disable-pip-version-check --no-build-isolation --no-deps -w wheels ./native
	rm -rf native/build native/*.egg-info
	touch $@

$(NATIVE): $(WHEEL)
	$(PY) -m pip install -q --disable-pip-version-check --force-reinstall --no-deps $(WHEEL)
	touch $@

native: $(NATIVE)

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

pytest: $(PKG)
	$(PY) -m pytest

# The installable extension zip, made by Blender's own extension tool.
BLENDER_EXT = $(shell $(PY) -c "import importlib.util as u, pathlib as p; \
  d = p.Path(u.find_spec('bpy').origin).parent; print(next(d.glob('*/scripts/addons_core/bl_pkg/cli/blender_ext.py')))")

extension: $(NATIVE)
	$(PY) $(BLENDER_EXT) validate .
	mkdir -p build/extension
	$(PY) $(BLENDER_EXT) build --source-dir . --output-dir build/extension

clean:
	rm -rf build wheels out native/build native/*.egg-info $(NATIVE) $(PKG)
