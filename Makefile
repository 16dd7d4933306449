# The two quick-start commands (`make demo`, `make test`) bootstrap .venv from nothing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test lint format bench clean vcan-e2e

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m rovd.hil.demo --out out/demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) -m pytest -q

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) bench/sim_speed.py

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache build rovd.egg-info

# The bench on real SocketCAN: Debian's kernel in a qemu VM with vcan0 (.ci/vm.py; root, apt).
# VCAN_E2E_OPTIONAL=1 (CI): a machine that cannot make the VM says so and passes.
# VCAN_TESTS: which of tests/e2e/vcan to run (default all).
VCAN_TESTS ?= tests/e2e/vcan
vcan-e2e: $(STAMP)
	@rm -rf out/vm/trials; $(PY) .ci/vm.py --install --timeout 900 --work out/vm --env ROVD_VCAN_KEEP=$(CURDIR)/out/vm/trials \
		--env PYTHONPATH=$(CURDIR)/tests/e2e/vcan/guest -- \
		$(PY) -m pytest -q -s -p no:cacheprovider -o addopts='-ra' $(VCAN_TESTS); rc=$$?; \
	if [ $$rc -eq 3 ] && [ -n "$(VCAN_E2E_OPTIONAL)" ]; then \
		echo "vcan-e2e: NOT RUN: no VM on this machine (reason above)"; exit 0; fi; exit $$rc
