# usdskin-wrinkles: the two commands are `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
RENDER_VENV := .venv-render
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
RENDER_STAMP := $(RENDER_VENV)/.installed
OUT ?= out/demo
# the render venv the package uses (it never assumes a repo: see docs/render.md)
export USDSKIN_WRINKLES_RENDER_PYTHON ?= $(abspath $(RENDER_VENV))/bin/python

.PHONY: install render-env demo test test-fast lint render bench schema clean

$(PY):
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (set PYTHON=...)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e ".[usd,test,dask]"
	@touch $@

install: $(STAMP)

# Headless Storm (real Hydra) lives in its own venv: the bpy wheel bundles a pxr
# build with UsdImagingGL that must never share a process with usd-core. scipy makes
# it a DCC host too: tests/usd/test_dcc_host.py runs inspect, validate and process there,
# inside bpy's own pxr (and bpy's OpenImageIO).
$(RENDER_STAMP):
	$(PYTHON) -m venv $(RENDER_VENV)
	$(RENDER_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(RENDER_VENV)/bin/python -m pip install --quiet "bpy==5.0.1" "numpy<2" "PyOpenGL>=3.1.7,<4" \
	    "scipy>=1.11,<2"
	@touch $@

render-env: $(RENDER_STAMP)

demo: $(STAMP) $(RENDER_STAMP)
	$(PY) examples/demo.py --out $(OUT)

test: $(STAMP) $(RENDER_STAMP)
	$(PY) -m pytest -q

# the inner loop: everything but the slow (> ~3 s) and the Dask tests
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow and not dask"

lint: $(STAMP)
	$(VENV)/bin/ruff check usdskin_wrinkles tests examples benchmarks

render: $(STAMP) $(RENDER_STAMP)
	@test -n "$(STAGE)" || { echo "usage: make render STAGE=stage.usda [FRAMES=A:B[:STEP]]"; exit 2; }
	$(VENV)/bin/usdskin-wrinkles render $(STAGE) -o $(OUT)/render $(if $(FRAMES),--frames $(FRAMES))

bench: $(STAMP)
	for b in benchmarks/[!_]*.py; do $(PY) $$b || exit 1; done

# Regenerate usdskin_wrinkles/plugins/skinWrinkles (plugins/ links to it) from
# schema/schema.usda with usd-core's usdGenSchema.
schema: $(STAMP)
	$(PY) -m usdskin_wrinkles.tools.genschema
	$(PY) -m usdskin_wrinkles.tools.schemadoc

clean:
	rm -rf $(VENV) $(RENDER_VENV) out .pytest_cache
