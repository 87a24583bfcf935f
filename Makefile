# rsk: `make demo` runs the main job on the embedded defaults, `make test` the whole suite.
# Both install everything first (a .venv, torch 2.13.0 CPU, the project, Java, Graphviz, ...).

VENV    ?= .venv
PY      := $(VENV)/bin/python
RSK     := $(VENV)/bin/rsk
STAMP   := $(VENV)/.rsk-installed
DEMO    ?= build/demo
SUDO    := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: install system-deps test test-fast demo model bench clean

install: $(STAMP)

# The stamp is rebuilt when the packaging changes, so `make test` after a pull re-installs.
$(STAMP): pyproject.toml Makefile
	@$(MAKE) --no-print-directory system-deps
	@test -x $(PY) || python3 -m venv $(VENV)
	# torch first, pinned: the CPU build on local disk. Unpinned, pip would pull a CUDA build of several GB.
	$(PY) -m pip install --disable-pip-version-check -q torch==2.13.0
	$(PY) -m pip install --disable-pip-version-check -q -e '.[test]'
	@touch $(STAMP)

# Programs rsk drives: Java for HermiT and METEOR, Graphviz for pictures, Chromium for the viewer
# tests, Virtuoso as a second real SPARQL server; WordNet 3.0 (wordnet-base) for the tests that check
# the ontology's synset offsets. Installed only where missing.
system-deps:
	@missing=""; \
	command -v java >/dev/null 2>&1 || missing="$$missing default-jre-headless"; \
	command -v dot >/dev/null 2>&1 || missing="$$missing graphviz"; \
	command -v chromium >/dev/null 2>&1 || missing="$$missing chromium"; \
	command -v virtuoso-t >/dev/null 2>&1 || missing="$$missing virtuoso-opensource"; \
	test -f /usr/share/wordnet/data.noun || missing="$$missing wordnet-base"; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	fi

test: install
	$(VENV)/bin/pytest

test-fast: install
	$(VENV)/bin/pytest -m "not slow"

# The main job on the embedded defaults: the ontology checked, then the whole path on the example
# video: caption -> dynamic graph -> SHACL check -> a SPARQL question answered.
demo: install
	$(RSK) reason
	$(RSK) stats
	$(RSK) report --fail-on error
	@mkdir -p $(DEMO)
	$(RSK) caption examples/pour.mp4 --tail --base urn:rsk:run:demo/ --out $(DEMO)/pour.trig \
	  --attention-video $(DEMO)/pour_attention.mp4 --no-progress
	@# Violations are findings about what the model saw (exit 1), not a failed demo.
	$(RSK) validate $(DEMO)/pour.trig || [ $$? -eq 1 ]
	@echo "What happened to the glass cup?"
	$(RSK) sparql $(DEMO)/pour.trig --file examples/queries/glass_cup.rq
	$(RSK) draw $(DEMO)/pour.trig -o $(DEMO)/pour.svg
	$(RSK) view $(DEMO)/pour.trig -o $(DEMO)/pour.html
	@echo "demo outputs in $(DEMO)/: pour.trig, pour_attention.mp4, pour.svg, pour.html"

# Reproduce the shipped checkpoint and docs/results.md (synthetic data, every variant, scores).
model: install
	RSK=$(RSK) tools/make_model.sh

bench: install
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf build .pytest_cache
