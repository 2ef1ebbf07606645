# The two commands of the README: `make demo` and `make test`. Both build their
# virtual environments from nothing (Python 3.11 and the package registries).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
VENV_BL := .venv-blender
PIP_FLAGS := --disable-pip-version-check -q

.PHONY: demo test test-core test-blender bench blender-extension clean venv venv-blender openfoam

$(VENV)/.stamp: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install $(PIP_FLAGS) --upgrade pip
	$(VENV)/bin/python -m pip install $(PIP_FLAGS) -e '.[test]'
	touch $@

venv: $(VENV)/.stamp

# Blender's Python module pins numpy < 2: its own environment, which also
# proves the core on numpy 1.26.
$(VENV_BL)/.stamp: pyproject.toml
	$(PYTHON) -m venv $(VENV_BL)
	$(VENV_BL)/bin/python -m pip install $(PIP_FLAGS) --upgrade pip
	$(VENV_BL)/bin/python -m pip install $(PIP_FLAGS) 'bpy==5.0.*' 'numpy<2' pytest hypothesis 'gmsh>=4.11'
	$(VENV_BL)/bin/python -m pip install $(PIP_FLAGS) -e .
	touch $@

venv-blender: $(VENV_BL)/.stamp

demo: $(VENV)/.stamp
	$(VENV)/bin/metriccoarsen demo demo_out

test: test-core test-blender

# OpenFOAM's checkMesh judges the coarse levels (tests/compare/test_checkmesh.py):
# Debian's package when we are root and it is missing; otherwise those tests skip.
openfoam:
	@command -v checkMesh >/dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openfoam >/dev/null; } ; } || \
	  echo "openfoam not installed: the checkMesh tests will skip"

test-core: $(VENV)/.stamp openfoam
	$(VENV)/bin/python -m pytest -q -ra tests

test-blender: $(VENV_BL)/.stamp
	$(VENV_BL)/bin/python -m pytest -q -ra tests/blender tests/test_numpy126.py

bench: $(VENV)/.stamp
	$(VENV)/bin/python benchmarks/run_all.py

blender-extension: $(VENV)/.stamp
	$(VENV)/bin/python blender_addon/build_extension.py --out dist

clean:
	rm -rf $(VENV) $(VENV_BL) dist build demo_out
