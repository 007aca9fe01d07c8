# physaug: `make demo` runs the main job on the bundled sample, `make test` runs the tests.
# Both create .venv and install what they need (torch==2.13.0 first: a CPU build).
VENV   ?= .venv
PYTHON ?= python3
PY      = $(VENV)/bin/python
PIP     = $(PY) -m pip --disable-pip-version-check -q
STAMP   = $(VENV)/.installed
OUT    ?= out/demo

.PHONY: install demo test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install torch==2.13.0
	$(PIP) install -e '.[all,dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/physaug info data/sample/cmu/07_05-walk.amc data/sample/cmu/11_01-kick.amc data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc
	$(VENV)/bin/physaug show data/sample/cmu/07_05-walk.amc data/sample/cmu/11_01-kick.amc --layout side --fps 30 --out $(OUT)/sample.gif
	$(VENV)/bin/physaug show data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc --out $(OUT)/kick_sheet.png
	$(VENV)/bin/physaug augment --config configs/demo.toml --out $(OUT)/augment
	@echo "demo outputs in $(OUT)/ (report: $(OUT)/augment/report/index.html)"

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	# every benchmark with a --quick mode (the others need a trained model or minutes of training)
	for b in benchmarks/*.py; do grep -q -- '"--quick"' $$b || continue; echo "== $$b"; $(PY) $$b --quick || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache
