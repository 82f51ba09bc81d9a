# Two commands: `make demo` and `make test`. Each sets up .venv (once, again when
# pyproject.toml changes) and then runs.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test bench figures clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	@mkdir -p out
	$(BIN)/reflectorcli layout maps/paper-1m.yaml -o out/paper-1m.layout.yaml --plot out/paper-1m.svg
	$(BIN)/reflectorcli check maps/paper-1m.yaml --layout out/paper-1m.layout.yaml --plot out/paper-1m.coverage.svg
	$(BIN)/reflectorcli run missions/pick-run.yaml --plot out/pick-run.svg --trace out/pick-run.trace.csv
	$(BIN)/reflectorcli optimize maps/paper-1m.yaml -o out/paper-1m.opt.layout.yaml --plot out/paper-1m.opt.svg
	$(BIN)/reflectorcli check maps/paper-1m.yaml --layout out/paper-1m.opt.layout.yaml
	$(BIN)/reflectorcli survey maps/paper-1m.yaml --format csv,html,svg,dxf,imk -o out/survey
	$(BIN)/reflectorcli tune missions/tune-poor-gains.yaml -o out/tuned.yaml
	$(BIN)/reflectorcli batch out/tuned.yaml --runs 20 -o out/runs.csv --plot out/runs.svg
	$(BIN)/reflectorcli import-dxf maps/small-warehouse.dxf -o out/small-warehouse.yaml --grid-m 1 && $(BIN)/reflectorcli check out/small-warehouse.yaml
	@echo "demo outputs in out/: layout, coverage and mission drawings, trace, survey sheets, tuned mission, batch runs"

test: $(STAMP)
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m mypy --strict reflectorcli
	$(BIN)/python -m pytest -q -n 2

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# every figure the README quotes, regenerated into docs/figures.md (one section per benchmark;
# FIGURES=bench_sim,bench_optimize reruns only those and keeps the rest)
figures: $(STAMP)
	$(BIN)/python benchmarks/figures.py -o docs/figures.md $(if $(FIGURES),--only $(FIGURES))

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
