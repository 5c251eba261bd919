# Everything a fresh machine needs: `make demo` runs the main job, `make test` the tests.
#
# Each supported Blender release has its own venv with bpy from PyPI (Blender as a module),
# built for one Python: 4.2 and 4.5 on Python 3.11, 5.2 and 5.3 on Python 3.13.
#   make test                  the suite on the current LTS (BLENDER=5.2, venv .venv)
#   make test BLENDER=4.2      the suite on another release (venv .venv-4.2)
#   make test-all              the suite on every supported release, two at a time (TEST_JOBS=1: one by one)
#   make test-sdk              the Spectacular AI SDK's checks of synthetic recordings (sdk_tests/)
#   make test-wheel            the pip package: its wheel built, installed alone, the core's tests run on it
BLENDERS := 4.2 4.5 5.2 5.3
BLENDER ?= 5.2
ifeq ($(filter $(BLENDER),$(BLENDERS)),)
$(error BLENDER=$(BLENDER) is not supported; choose one of $(BLENDERS))
endif
PYTHON_VERSION := $(if $(filter 4.%,$(BLENDER)),3.11,3.13)
VENV := $(if $(filter 5.2,$(BLENDER)),.venv,.venv-$(BLENDER))
PY := $(VENV)/bin/python
REQUIREMENTS := requirements/blender-$(BLENDER).txt

.PHONY: venv browser ffmpeg sdk-venv demo test test-all test-sdk test-wheel build bench clean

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

# The Spectacular AI SDK (free for non-commercial use) is a test oracle only: it has its own venv,
# for the Python its wheel and the checks need, and the extension never imports it.
SDK_VENV := .venv-sdk
SDK_PY := $(SDK_VENV)/bin/python
SDK_RECORDINGS ?= out/sdk

sdk-venv: $(SDK_VENV)/.installed

$(SDK_VENV)/.installed: requirements/sdk.txt
	@python=$$(tools/find_python 3.11) || exit 1; \
	if [ -e $(SDK_PY) ] && ! $(SDK_PY) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then \
		echo "$(SDK_VENV) was made by another Python: making it anew"; rm -rf $(SDK_VENV); fi; \
	[ -e $(SDK_PY) ] || { echo "making $(SDK_VENV) for the Spectacular AI SDK with $$python"; $$python -m venv $(SDK_VENV); }
	$(SDK_PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	$(SDK_PY) -m pip install --quiet --disable-pip-version-check -r requirements/sdk.txt
	touch $@

# The SDK's Replay decodes the recordings' videos with the ffmpeg command: Debian's package,
# installed here when it is missing (as root, else with sudo).
ffmpeg:
	@command -v ffmpeg >/dev/null 2>&1 || { \
		echo "installing Debian's ffmpeg (the SDK's Replay reads the recordings' videos with it)"; \
		sudo=$$([ "$$(id -u)" = 0 ] || echo sudo); \
		$$sudo apt-get install -y ffmpeg || { $$sudo apt-get update && $$sudo apt-get install -y ffmpeg; }; }

# Renders the recordings of sdk_tests/recordings.py with Blender 5.2's bpy (kept when already
# there with the same options), then runs the SDK's checks of them in the SDK's venv.
test-sdk: sdk-venv ffmpeg
	@$(MAKE) --no-print-directory venv BLENDER=5.2
	@started=$$(date +%s); \
	echo "== rendering the recordings into $(SDK_RECORDINGS)"; \
	.venv/bin/python sdk_tests/recordings.py $(SDK_RECORDINGS) || exit 1; \
	rendered=$$(date +%s); \
	echo "== the Spectacular AI SDK's checks ($$($(SDK_PY) -c 'import importlib.metadata as m; print(m.version("spectacularAI"))'))"; \
	SDK_RECORDINGS=$(abspath $(SDK_RECORDINGS)) $(SDK_PY) -m pytest -q -s --tb=short sdk_tests; status=$$?; \
	echo "test-sdk: rendering $$((rendered - started)) s, checks $$(($$(date +%s) - rendered)) s"; exit $$status

# The pip package (pyproject.toml: addon/ as camera_imu_calibration, the camera-imu-calibration
# command). The wheel is built from this tree into dist/, then, for each Python, installed into a
# new venv of its own (.venv-wheel-X.Y) with its dependencies (at requirements/wheel.txt's
# versions) and pytest, and nothing else; there the tests that need no bpy run against the
# installed package (tests/conftest.py's wheel mode), the command line's outputs compared with
# bin/calibration's in the Blender venv of the same Python (4.2's for 3.11, 5.2's for 3.13).
# The two Pythons' runs go side by side; their logs are out/test-wheel-X.Y.log.
WHEEL_PYTHONS := 3.11:4.2 3.13:5.2

test-wheel: venv
	@$(MAKE) --no-print-directory venv BLENDER=4.2
	@rm -rf build camera_imu_calibration.egg-info dist/camera_imu_calibration-*.whl
	$(PY) -m pip wheel --quiet --disable-pip-version-check --no-deps . -w dist
	@rm -rf build camera_imu_calibration.egg-info
	@started=$$(date +%s); wheel=$$(ls dist/camera_imu_calibration-*-py3-none-any.whl) || exit 1; mkdir -p out; \
	for pair in $(WHEEL_PYTHONS); do \
		version=$${pair%%:*}; python=$$(tools/find_python $$version) || exit 1; venv=.venv-wheel-$$version; \
		rm -rf $$venv && $$python -m venv $$venv || exit 1; \
		$$venv/bin/python -m pip install --quiet --disable-pip-version-check -c requirements/wheel.txt "$$wheel" pytest || exit 1; \
	done; \
	pids=""; for pair in $(WHEEL_PYTHONS); do \
		version=$${pair%%:*}; blender=$${pair##*:}; blender_venv=$$([ $$blender = 5.2 ] && echo .venv || echo .venv-$$blender); \
		CALIBRATION_TEST_WHEEL="$(CURDIR)/$$wheel" CALIBRATION_TEST_BLENDER_PYTHON="$(CURDIR)/$$blender_venv/bin/python" \
			.venv-wheel-$$version/bin/python -P -m pytest -q -p no:cacheprovider tests > out/test-wheel-$$version.log 2>&1 & \
		pids="$$pids $$!"; \
	done; \
	failed=""; set -- $$pids; for pair in $(WHEEL_PYTHONS); do \
		version=$${pair%%:*}; wait $$1 || failed="$$failed $$version"; shift; \
		echo "== the core's tests on the installed $$wheel, Python $$version"; cat out/test-wheel-$$version.log; \
	done; \
	echo "test-wheel: $$(($$(date +%s) - started)) s"; \
	if [ -n "$$failed" ]; then echo "the wheel's tests failed on Python$$failed"; exit 1; fi

demo: venv
	$(PY) tools/demo.py

test: venv browser
	@echo "== tests on Blender $(BLENDER) ($$($(PY) -c 'import bpy; print(bpy.app.version_string)'), Python $(PYTHON_VERSION))"
	$(PY) -m pytest -q tests

# Every release, each in its own venv, TEST_JOBS suites at a time (a suite keeps about one core
# busy: 3:10 of CPU in 2:47 on 2 cores, so two side by side finish the four in about half the time).
# The venvs and the browser are installed first, one at a time; each suite's output is printed
# whole when it ends (make's --output-sync); a failure on one does not stop the others.
TEST_JOBS ?= 2
SUITES := $(addprefix suite-,$(BLENDERS))
.PHONY: $(SUITES)

test-all:
	@for blender in $(BLENDERS); do $(MAKE) --no-print-directory venv BLENDER=$$blender || exit 1; done
	@$(MAKE) --no-print-directory browser
	@rm -f out/suites-failed; started=$$(date +%s); \
	if $(MAKE) --no-print-directory -k -j$(TEST_JOBS) --output-sync=recurse $(SUITES); then \
		echo "tests passed on Blender $(BLENDERS) in $$(($$(date +%s) - started)) s ($(TEST_JOBS) at a time)"; \
	else echo "tests failed on Blender$$(cat out/suites-failed 2>/dev/null | tr -d '\n')"; rm -f out/suites-failed; exit 1; fi

$(SUITES): suite-%:
	@mkdir -p out; started=$$(date +%s); \
	$(MAKE) --no-print-directory test BLENDER=$* || { echo " $*" >> out/suites-failed; \
		echo "== tests failed on Blender $*"; exit 1; }; \
	echo "== Blender $*: $$(($$(date +%s) - started)) s"

build: venv
	$(PY) tools/build_extension.py

bench: venv
	$(PY) benchmarks/camera_models.py

clean:
	rm -rf out dist build camera_imu_calibration.egg-info .venv-wheel-*
