# trihex: `make demo` and `make test` do all set-up on a fresh Debian machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# test workers (pytest-xdist; one test file per worker, so module fixtures run once)
TEST_WORKERS ?= auto

# drjit's LLVM backend (variant llvm_ad_rgb) aborts with "LLVM ERROR: Cannot select ...
# fminimum" on LLVM 14/15: it needs LLVM >= 19, found by trihex.llvm (the same search the
# studies use) or installed by `make llvm`.
FIND_LLVM = $$($(BIN)/python -m trihex.llvm 2>/dev/null)
WITH_LLVM = DRJIT_LIBLLVM_PATH="$(FIND_LLVM)"

.PHONY: all setup llvm browser test demo bench clean

all: test

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $@

llvm: $(VENV)/.installed
	@if [ -n "$(FIND_LLVM)" ]; then \
	  echo "LLVM for drjit: $(FIND_LLVM)"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing libllvm19 (drjit's LLVM backend needs LLVM 19)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null; \
	  [ -n "$(FIND_LLVM)" ] || { echo "error: libllvm19 installed but no libLLVM >= 19 found"; exit 1; }; \
	else \
	  echo "error: drjit's LLVM backend needs LLVM 19 (LLVM 14/15 abort with 'Cannot select ... fminimum')."; \
	  echo "  fix: sudo apt-get update && sudo apt-get install -y libllvm19, then"; \
	  echo "       export DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"; \
	  exit 1; \
	fi

setup: $(VENV)/.installed llvm

# headless Chromium for the report page's browser test: Debian's 'chromium', installed as
# root when missing; elsewhere the test is skipped with a message (never a failed set-up)
browser:
	@if command -v chromium >/dev/null || command -v chromium-browser >/dev/null || \
	  command -v google-chrome >/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing chromium (the report page's browser test)"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium \
	    >/dev/null) || echo "note: chromium could not be installed; its test is skipped"; \
	else echo "note: no chromium; the report page's browser test is skipped"; fi

test: setup browser
	$(WITH_LLVM) $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile

demo: setup
	$(WITH_LLVM) $(BIN)/trihex fig2 --out results/fig2
	mkdir -p results/demo
	$(WITH_LLVM) $(BIN)/trihex render -o results/demo/path_box.exr
	$(WITH_LLVM) $(BIN)/trihex study pixel --scenes aa_checker,path_box \
	  --samplers independent,multijitter,trihex --filter gaussian \
	  --spp 4,16,64 --seeds 2 --bias-renders 0 --out results/demo

bench: setup
	mkdir -p results/bench
	$(WITH_LLVM) $(BIN)/trihex bench --render --process --process-film 64 --process-adaptive 64 \
	  --density scenes/envmaps/sunset.exr \
	  --tables blue-type,step,ramp,blue --chart results/bench/throughput.png

clean:
	rm -rf results .pytest_cache
