# texgraph: `make run` starts the service on an example; `make test` runs every test.
# Both create .venv when missing, install the project (with its dev extras) into it, and run
# `texgraph warmup`, which compiles every numba kernel into the on-disk cache (about half a
# minute on 2 cores the first time; a few seconds to check a warm cache afterwards). Both also install
# the web editor's canvas library with npm (`npm ci` in web/, from web/package-lock.json) into
# the git-ignored web/node_modules; that needs Debian's npm, installed when missing. `make test`
# also installs the tests' JavaScript tools: the glTF validator, three.js and the MikkTSpace
# reference (`npm ci` in tests/node).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
WEB_STAMP := web/node_modules/.installed-stamp
TEST_NODE_STAMP := tests/node/node_modules/.installed-stamp
PYTEST_ARGS ?=

.PHONY: run test warm bench figures docs lint chromium web-deps test-node-deps clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

# Debian's Chromium for the browser tests (playwright drives it; no browser download).
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the browser tests"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) \
	  >/dev/null || { echo "could not install chromium"; exit 1; }; }

# The web editor's node-canvas library, @comfyorg/litegraph, pinned in web/package.json and
# web/package-lock.json, into web/node_modules (never committed; the service serves it at
# /node_modules/...). `npm ci` starts from an empty node_modules, so the stamp is made after.
web-deps: $(WEB_STAMP)

$(WEB_STAMP): web/package.json web/package-lock.json
	@command -v npm >/dev/null 2>&1 || { \
	  echo "installing Debian's npm for the web editor's canvas library"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq npm nodejs) \
	  >/dev/null 2>&1 || { echo "npm is missing: install Debian's npm" \
	  "(apt-get install npm), then run make again"; exit 1; }; }
	cd web && npm ci --ignore-scripts --no-audit --no-fund
	@touch $(WEB_STAMP)

# The tests' JavaScript tools, gltf-validator, three and mikktspace, pinned in tests/node/package.json
# and tests/node/package-lock.json, into tests/node/node_modules (never committed).
test-node-deps: $(TEST_NODE_STAMP)

$(TEST_NODE_STAMP): tests/node/package.json tests/node/package-lock.json
	@command -v npm >/dev/null 2>&1 || { \
	  echo "installing Debian's npm for the export tests' glTF validator and three.js"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq npm nodejs) \
	  >/dev/null 2>&1 || { echo "npm is missing: install Debian's npm" \
	  "(apt-get install npm), then run make again"; exit 1; }; }
	cd tests/node && npm ci --ignore-scripts --no-audit --no-fund
	@touch $(TEST_NODE_STAMP)

# Compile (first time) or load-check every kernel, so no request or test pays for compiling.
warm: $(STAMP)
	$(VENV)/bin/texgraph warmup --all

run: warm web-deps
	$(VENV)/bin/texgraph serve --host 127.0.0.1 --port 8000

test: $(STAMP) lint chromium web-deps test-node-deps warm
	$(PY) -m pytest -n 2 --dist loadgroup $(PYTEST_ARGS)

# accuracy.py also runs (and prints) bench/noise.py, bench/sampling.py and bench/startup.py.
bench: $(STAMP)
	$(PY) bench/render.py
	$(PY) bench/service.py
	$(PY) bench/load.py
	$(PY) bench/schemathesis_cli.py
	$(PY) bench/accuracy.py

# Two revisions' benchmarks interleaved in one run, as speed-ups with their spread
# (bench/compare.py): make compare BASE=rev [HEAD=rev] [BENCH="noise.py --runs 5"] [ROUNDS=5]
# [COMPARE_ARGS='--columns "total ms,fps"']; without HEAD, the working tree as it is now.
.PHONY: compare
compare: $(STAMP)
	@test -n "$(BASE)" || { echo "make compare: set BASE=<git revision>"; exit 2; }
	$(PY) bench/compare.py $(BASE) $(HEAD) --rounds $(or $(ROUNDS),5) \
	  $(if $(BENCH),--bench "$(BENCH)") $(COMPARE_ARGS)

figures: $(STAMP)
	$(PY) tools/figures.py

# docs/nodes.md from the node registry, docs/api.md from the public names' docstrings (pdoc's
# doc model); tests/test_docs.py fails when either is stale.
docs: $(STAMP)
	$(PY) tools/gen_docs.py
	$(PY) tools/gen_api_docs.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) out .pytest_cache web/node_modules tests/node/node_modules
