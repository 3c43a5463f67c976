# The two commands of the README: `make demo` and `make test`. Both create .venv and install.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# pytest exits 5 when it collected no tests; that is a broken suite, never a pass.
PYTEST_NO_TESTS := 5

.PHONY: install install-ros2 system-tools demo test lint bench recordings screenshot clean

$(VENV)/.installed-test: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

# A stop signal in tbsnav's first milliseconds is held until its handlers are set (deploy/python/README.md).
HOLD_SIGNALS := deploy/python/00-tbsnav-hold-signals.pth
$(VENV)/.installed-signals: $(HOLD_SIGNALS) $(VENV)/.installed-test
	cp $(HOLD_SIGNALS) "$$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_path("purelib"))')/"
	touch $@

# The ROS 2 bridge's wheels (the ros2 extra, ~260 MB): the tests and benchmarks need them, the demo does not.
$(VENV)/.installed-ros2: $(VENV)/.installed-test
	$(BIN)/python -m pip install --quiet -e '.[test,ros2]'
	touch $@

# Every numba kernel compiled once, ahead of need, into the cache every process of this checkout loads
# (`tbsnav kernels`: about a minute the first time, seconds after), so that no service's first start and
# no test pays for a compile (docs/running.md#compiled-kernels).
install: $(VENV)/.installed-test $(VENV)/.installed-signals
	$(BIN)/tbsnav kernels
install-ros2: install $(VENV)/.installed-ros2

# What the tests need of the machine, from the distribution when missing: Debian's Chromium, which the
# console's browser test drives through Playwright (whose own browser download cannot work here);
# iproute2 (ip netns) for the two-host tests; openssl for deploy/secure/make-certs.
SYSTEM_TOOLS := chromium:chromium ip:iproute2 openssl:openssl
# Without root, sudo is asked (without a password prompt); failing that, nothing is run and the missing
# packages are named, so that someone with root can install them.
system-tools:
	@missing=$$(for pair in $(SYSTEM_TOOLS); do command -v $${pair%%:*} >/dev/null || echo $${pair#*:}; done); \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ]; then as_root=""; \
	elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then as_root="sudo -n"; \
	else echo "make: the tests need $$(echo $$missing) (not installed); as root: apt-get install -y $$(echo $$missing)" >&2; exit 1; fi; \
	$$as_root apt-get update && $$as_root apt-get install -y $$missing

demo: install
	$(BIN)/tbsnav demo

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint system-tools install-ros2
	@$(BIN)/python -m pytest; rc=$$?; \
	if [ $$rc -eq $(PYTEST_NO_TESTS) ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

bench: install system-tools install-ros2
	$(BIN)/python -m bench

# The committed recordings of recordings/: real runs of the system, remade (see recordings/README.md).
recordings: install
	$(BIN)/python recordings/make_recordings.py

# The README's picture of the console: the browser test's screenshot, saved where the README shows it.
screenshot: install system-tools
	TBSNAV_SCREENSHOT=docs/img/console.png $(BIN)/python -m pytest -q tests/e2e/test_console.py -k papers_command

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache .hypothesis out
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
