# Set-up and checks. `make demo` and `make test` each create .venv/ on first use, from the lock.
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock
# The same suite against the newest release inside every open range of pyproject.toml (`make test-latest`).
LATEST := .venv-latest
PIP_TOOLS := pip-tools==7.7.0

.PHONY: demo test test-slow test-latest lint bench lock

# Every dependency, transitive and build ones included, at the version in the lock; the project itself
# without resolving again (--no-deps), built by the lock's setuptools (--no-build-isolation).
# torch is 2.13.0+cpu: the CPU build that lies on this machine's disk (pip's find-links).
$(STAMP): $(LOCK) pyproject.toml
	python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -r $(LOCK)
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/geomagnav demo

lint: $(STAMP)
	$(BIN)/ruff check src tests examples analysis

test: lint
	$(BIN)/pytest -q

test-slow: $(STAMP)
	$(BIN)/pytest -q -m slow

bench: $(STAMP)
	$(BIN)/geomagnav bench --json results/bench.json

# Refresh the lock: the newest versions that pyproject.toml's ranges allow, resolved for Python 3.11.
lock: $(STAMP)
	$(BIN)/pip install -q $(PIP_TOOLS)
	$(BIN)/pip-compile -q --upgrade --extra test --strip-extras --allow-unsafe --no-emit-index-url \
	    --no-emit-find-links --output-file $(LOCK) pyproject.toml

# A fresh venv of the newest versions (no lock), then the suite: an upstream release that breaks us shows
# here before the lock is refreshed.
test-latest:
	rm -rf $(LATEST)
	python3 -m venv $(LATEST)
	$(LATEST)/bin/pip install -q --upgrade pip
	$(LATEST)/bin/pip install -q -e '.[test]'
	$(LATEST)/bin/ruff check src tests examples analysis
	$(LATEST)/bin/pytest -q
