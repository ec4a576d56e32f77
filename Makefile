# One entry point for people and CI. `make demo` and `make test` work on a fresh Debian machine:
# they install the system packages that are missing, build .venv and run. The venv is installed
# from constraints.txt (every package of the tree at an exact version); `make lock` rewrites it
# from the current .venv after pyproject.toml's ranges change. The engine's kernels are compiled
# for this CPU once, at setup, into numba's cache (the first map would otherwise).
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
APT_PKGS := python3-venv libusb-1.0-0 chromium

.PHONY: setup system-deps demo test lint typecheck pytest bench lock clean

setup: system-deps $(STAMP)

system-deps:
	@missing=""; for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,synth]'
	$(PY) -m graspability._warm_up
	touch $(STAMP)

demo: setup
	$(VENV)/bin/limbero demo

lint: setup
	$(VENV)/bin/ruff check .

typecheck: setup
	$(VENV)/bin/mypy

pytest: setup
	$(PY) -m pytest

test: lint typecheck pytest

bench: setup
	$(PY) bench/scoring.py

lock: setup
	$(PY) .ci/lock.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
