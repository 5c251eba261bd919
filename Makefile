# Everything a fresh machine needs: `make demo` runs the main job, `make test` the tests.
#
# Each supported Blender release has its own venv with bpy from PyPI (Blender as a module),
# built for one Python: 4.2 and 4.5 on Python 3.11, 5.2 and 5.3 on Python 3.13.
#   make test                  the suite on the current LTS (BLENDER=5.2, venv .venv)
#   make test BLENDER=4.2      the suite on another release (venv .venv-4.2)
#   make test-all              the suite on every supported release, one after the other
BLENDERS := 4.2 4.5 5.2 5.3
BLENDER ?= 5.2
ifeq ($(filter $(BLENDER),$(BLENDERS)),)
$(error BLENDER=$(BLENDER) is not supported; choose one of $(BLENDERS))
endif
PYTHON_VERSION := $(if $(filter 4.%,$(BLENDER)),3.11,3.13)
VENV := $(if $(filter 5.2,$(BLENDER)),.venv,.venv-$(BLENDER))
PY := $(VENV)/bin/python
REQUIREMENTS := requirements/blender-$(BLENDER).txt

.PHONY: venv browser demo test test-all build bench clean

venv: $(VENV)/.installed

# A venv made by another Python (an older release of this Makefile) is made anew.
$(VENV)/.installed: $(REQUIREMENTS)
	@python=$$(tools/find_python $(PYTHON_VERSION)) || exit 1; \
	if [ -e $(PY) ] && ! $(PY) -c 'import sys; sys.exit("%d.%d" % sys.version_info[:2] != "$(PYTHON_VERSION)")' 2>/dev/null; then \
		echo "$(VENV) was made by another Python: making it anew"; rm -rf $(VENV); fi; \
	[ -e $(PY) ] || { echo "making $(VENV) for Blender $(BLENDER) with $$python"; $$python -m venv $(VENV); }
	$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	$(PY) -m pip install --quiet --disable-pip-version-check -r $(REQUIREMENTS)
	touch $@

# The report's test (tests/review/test_report_page.py) loads pages in headless Chromium: Debian's
# package, installed here when it is missing (as root, else with sudo).
browser:
	@[ -x /usr/bin/chromium ] || command -v chromium >/dev/null 2>&1 || { \
		echo "installing Debian's chromium (the report's browser test)"; \
		sudo=$$([ "$$(id -u)" = 0 ] || echo sudo); \
		$$sudo apt-get install -y chromium || { $$sudo apt-get update && $$sudo apt-get install -y chromium; }; }

demo: venv
	$(PY) tools/demo.py

test: venv browser
	@echo "== tests on Blender $(BLENDER) ($$($(PY) -c 'import bpy; print(bpy.app.version_string)'), Python $(PYTHON_VERSION))"
	$(PY) -m pytest -q tests

# Every release, each in its own venv; a failure on one does not stop the others.
test-all:
	@failed=""; for blender in $(BLENDERS); do \
		$(MAKE) --no-print-directory test BLENDER=$$blender || failed="$$failed $$blender"; done; \
	if [ -n "$$failed" ]; then echo "tests failed on Blender$$failed"; exit 1; fi; \
	echo "tests passed on Blender $(BLENDERS)"

build: venv
	$(PY) tools/build_extension.py

bench: venv
	$(PY) benchmarks/camera_models.py

clean:
	rm -rf out dist
