# whitted-gl: every target bootstraps its own virtual environment from the pinned lock file.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Benchmarks run in a venv of their own: the test venv's pins plus Mitsuba 3 (requirements-bench.txt), whose
# LLVM variants need LLVM 19 (Debian bookworm's libllvm19, unpacked into dist/).
BENCH_VENV := .venv-bench
BENCH_PY := $(BENCH_VENV)/bin/python
BENCH_STAMP := $(BENCH_VENV)/.installed
LIBLLVM19 := dist/libllvm19/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1
export PYTHONPATH := $(CURDIR)

.PHONY: test test-versions render bench addon test-blender clean

$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==25.3
	$(PY) -m pip install --quiet -r requirements.lock
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

# The add-on's tests and the batch render on bpy 4.2.23, 4.5.18, 5.0.1 and 5.3.1 (Python 3.13, found on PATH
# or through pyenv), each in a venv of its own (.venv-bpy-*); the table goes to docs/blender.md.
test-versions: $(STAMP)
	$(PY) -m tests.versions

render: $(STAMP)
	mkdir -p renders
	$(PY) -m addon blend_scenes/whitted.blend -o renders/whitted.png --stats

$(BENCH_STAMP): requirements.lock requirements-bench.txt pyproject.toml
	$(PYTHON) -m venv $(BENCH_VENV)
	$(BENCH_PY) -m pip install --quiet --upgrade pip==25.3
	$(BENCH_PY) -m pip install --quiet -r requirements.lock -r requirements-bench.txt
	touch $(BENCH_STAMP)

$(LIBLLVM19):
	mkdir -p dist/libllvm19 && cd dist/libllvm19 && apt-get download 'libllvm19=1:19.1.7-3~deb12u1' \
		&& dpkg-deb -x libllvm19_*.deb . && rm libllvm19_*.deb

bench: $(BENCH_STAMP) $(LIBLLVM19)
	$(BENCH_PY) -m tests.bench

clean:
	rm -rf $(VENV) $(BENCH_VENV) .venv-bpy-* renders dist

# The Blender extension zips (one per platform) in dist/, wheels cached in dist/wheels.
addon: $(STAMP)
	$(PY) -m addon.package

# A real blender binary: Debian trixie's Blender 4.3.2 in a chroot (dist/blender-trixie, made on first
# use with mmdebstrap, ~1.3 GB; needs root) installs the extension, batch-renders, and checks brightness
# against Cycles.
test-blender: addon
	bash tests/blender/blender_chroot.sh
