# mi-envmap: set-up, demo, tests and benchmarks.
#   make demo       set up, then run the demo (outputs under out/)
#   make test       set up, then run every test, slow ones included (what CI runs)
#   make test-fast  the same without the tests marked slow
#   make test-jit-debug  a selection under Dr.Jit's bounds checks (every report fails)
#   make bench      run the benchmarks in bench/
#   make docs       build the documentation (docs/, into build/docs/html; examples executed)
#   make clean      remove outputs and caches (make distclean also removes .venv)
# Set-up (target venv): .venv with the package installed editable with its test
# and docs extras (again only when pyproject.toml changes), and a libLLVM >= 16 for Mitsuba's
# llvm_* variants (scripts/ensure-llvm.sh; installs Debian's libllvm19 as root).

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.mi-envmap-installed
PYTEST_ARGS ?=
# Test processes (pytest-xdist): one per core by default; TEST_WORKERS=0 runs the tests in
# pytest's own process. worksteal: an idle worker takes tests queued on a busy one, so
# that a file of long tests does not leave the other core idle.
TEST_WORKERS ?= auto
XDIST = -n $(TEST_WORKERS) --dist worksteal

.DEFAULT_GOAL := help
.PHONY: help venv demo test test-fast test-jit-debug bench docs clean distclean

help:
	@sed -n '2,8s/^# \{0,1\}//p' Makefile

$(PY):
	@if ! $(PYTHON) -m venv $(VENV); then \
	    if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	        echo "python3 -m venv failed: installing Debian's python3-venv"; \
	        rm -rf $(VENV); \
	        DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv && \
	        $(PYTHON) -m venv $(VENV); \
	    else \
	        echo "error: '$(PYTHON) -m venv' failed; install python3-venv (Debian) or set PYTHON=" >&2; \
	        exit 1; \
	    fi; \
	fi

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,docs]'
	@touch $@

venv: $(STAMP)
	@bash scripts/ensure-llvm.sh

demo: venv
	$(VENV)/bin/mi-envmap demo --force

test: venv chromium
	$(PY) -m pytest -q $(XDIST) $(PYTEST_ARGS)

test-fast: venv
	$(PY) -m pytest -q $(XDIST) -m 'not slow' $(PYTEST_ARGS)

# Dr.Jit's debug mode (tests/conftest.py, MI_ENVMAP_JIT_DEBUG=1): every gather, scatter
# and call index checked in the kernel; any report fails its test. The selection reaches
# every plugin and parameterization, per-vertex and per-pixel texgen, every filter and
# mip level, capture, compare and sweep (quoted: a test id's [...] is no glob).
JIT_DEBUG_TESTS := \
	tests/test_jit_debug.py \
	tests/plugins/test_emitters.py::test_4_weight_is_eval_over_pdf_and_pdf_direction_matches \
	tests/plugins/test_emitters.py::test_5_white_furnace \
	tests/maps/test_envmap.py::test_3_lookup_at_texel_centres_reproduces_texels \
	tests/maps/test_envmap.py::test_6b_mipmap_tiny_footprint_is_bilinear_and_huge_is_the_coarsest_level \
	'tests/plugins/test_reflectmap.py::test_2_per_vertex_converges_to_per_pixel_with_tessellation[sphere]' \
	'tests/plugins/test_reflectmap.py::test_1b_lone_mirror_in_every_parameterization_converges[equiarea]' \
	'tests/plugins/test_reflectmap.py::test_3_mipmap_cuts_aliasing_against_bilinear[cube]' \
	tests/plugins/test_reflectmap.py::test_5_view_dependent_sphere_map_follows_the_camera \
	tests/optics/test_capture.py::test_1_inside_a_glowing_box_the_capture_is_constant \
	tests/optics/test_capture.py::test_2_the_two_cube_methods_agree \
	tests/plugins/test_cubemap_texture.py::test_3b_mipmap_footprint_is_the_ray_cone_on_a_sphere \
	tests/plugins/test_cubemap_texture.py::test_3c_renders_as_a_bsdf_reflectance \
	'tests/polycube/test_polycube.py::test_6b_plugin_renders_what_a_direct_lookup_gives[mipmap]' \
	tests/compare/test_compare.py::test_1b_dynamic_mode_captures_from_the_object_for_every_pair \
	tests/sweep/test_sweep.py::test_8_tiny_sweep_writes_its_report_and_plots

test-jit-debug: venv
	MI_ENVMAP_JIT_DEBUG=1 $(PY) -m pytest -q $(XDIST) $(JIT_DEBUG_TESTS) $(PYTEST_ARGS)

bench: venv
	@shopt -s nullglob; scripts=(bench/*.py); \
	if [ $${#scripts[@]} -eq 0 ]; then echo "bench: no scripts in bench/"; exit 0; fi; \
	for s in "$${scripts[@]}"; do echo "== $$s"; $(PY) "$$s" || exit 1; done

# Warnings are errors, and every cross-reference must resolve (-n): what the slow test
# tests/test_docs.py checks too.
docs: venv
	$(PY) -m sphinx -b html -W --keep-going -n -q docs build/docs/html
	@echo "docs: build/docs/html/index.html"

# --- browser for the report test (tests/report/test_report.py, slow) ---------------------
# Headless Chromium opens report.html; installs Debian's chromium + chromium-driver
# as root when missing (scripts/ensure-chromium.sh). Run by `make test`.
.PHONY: chromium
chromium:
	@bash scripts/ensure-chromium.sh
# --- end browser --------------------------------------------------------------------

clean:
	rm -rf out build .pytest_cache .hypothesis *.egg-info docs/auto_examples docs/sg_execution_times.rst
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
