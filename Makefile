# whitted-gl: every target bootstraps its own virtual environment from the pinned lock file.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export PYTHONPATH := $(CURDIR)

.PHONY: test render bench addon test-blender clean

$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==25.3
	$(PY) -m pip install --quiet -r requirements.lock
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

render: $(STAMP)
	mkdir -p renders
	$(PY) -m addon blend_scenes/whitted.blend -o renders/whitted.png --stats

bench: $(STAMP)
	$(PY) -m tests.bench

clean:
	rm -rf $(VENV) renders dist

# The Blender extension zips (one per platform) in dist/, wheels cached in dist/wheels.
addon: $(STAMP)
	$(PY) -m addon.package

# A real blender binary: Debian trixie's Blender 4.3.2 in a chroot (dist/blender-trixie, made on first
# use with mmdebstrap, ~1.3 GB; needs root) installs the extension, batch-renders, and checks brightness
# against Cycles.
test-blender: addon
	bash tests/addon/blender_chroot.sh
