# The two commands of the README: `make reproduce` (the main job) and `make test`.
# Each creates the virtual environment in .venv on first use and installs environment.txt
# and the package into it.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# Datumaro (CVAT's export writer) for the import tests: a venv of its own, its pins conflict
# with environment.txt's (requirements-datumaro.txt says which)
DATUMARO_VENV ?= .venv-datumaro

.PHONY: reproduce reproduce-smoke test lint venv clean system-deps

venv: $(VENV)/.installed

$(VENV)/.installed: environment.txt requirements-interop.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -r environment.txt
	$(BIN)/python -m pip install --quiet -c environment.txt -r requirements-interop.txt
	@# label-studio-converter ships its own tests as a top-level package that shadows tests/
	rm -rf $(VENV)/lib/python*/site-packages/tests
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $@

# tests/datumaro_writer.py runs here (only Datumaro and its dependencies, not mowerlib)
$(DATUMARO_VENV)/.installed: requirements-datumaro.txt
	$(PYTHON) -m venv $(DATUMARO_VENV)
	$(DATUMARO_VENV)/bin/python -m pip install --quiet -r requirements-datumaro.txt
	touch $@

# the whole pipeline, then the table of its figures against the committed records' bands
reproduce: $(VENV)/.installed system-deps
	$(BIN)/mowerlib reproduce --check

reproduce-smoke: $(VENV)/.installed system-deps
	$(BIN)/mowerlib reproduce --smoke

lint: $(VENV)/.installed
	$(BIN)/ruff check .

# Debian packages the tests need (a real Mosquitto broker); installed when missing.
system-deps:
	@command -v mosquitto >/dev/null 2>&1 && command -v mosquitto_pub >/dev/null 2>&1 || { \
		if [ "$$(id -u)" = 0 ]; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mosquitto mosquitto-clients; \
		else \
			echo "mosquitto is missing: run 'sudo apt-get install mosquitto mosquitto-clients'" >&2; exit 1; \
		fi; }
	@# the TLS tests make a CA with openssl; the sweep tests put Ray in a loopback-only
	@# network namespace (unshare from util-linux, ip from iproute2)
	@{ command -v openssl && command -v unshare && command -v ip; } >/dev/null 2>&1 || { \
		if [ "$$(id -u)" = 0 ]; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openssl util-linux iproute2; \
		else \
			echo "openssl, unshare or ip is missing: run 'sudo apt-get install openssl util-linux iproute2'" >&2; exit 1; \
		fi; }
	@# headless MuJoCo rendering (MUJOCO_GL=egl): glvnd's EGL and OpenGL, Mesa's EGL vendor
	@# library and its software rasteriser (swrast/llvmpipe); Debian 12 package names
	@{ ldconfig -p | grep -q libEGL_mesa.so.0 && ldconfig -p | grep -q libOpenGL.so.0 && \
		ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; } || { \
		if [ "$$(id -u)" = 0 ]; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri; \
		else \
			echo "EGL rendering is missing: run 'sudo apt-get install libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri'" >&2; exit 1; \
		fi; }

test: $(VENV)/.installed $(DATUMARO_VENV)/.installed system-deps
	$(BIN)/ruff check .
	@# one pytest worker per CPU (pytest-xdist); a test file stays in one worker, so its module
	@# fixtures are made once
	MOWERLIB_DATUMARO_PYTHON=$(DATUMARO_VENV)/bin/python $(BIN)/python -m pytest -n auto --dist loadfile

clean:
	rm -rf $(VENV) $(DATUMARO_VENV)
