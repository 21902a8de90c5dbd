# sphpose — make targets. `make demo` and `make test` work on a fresh clone.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
TORCH  ?= torch==2.13.0
PROFILE ?= mini
DATA   ?=
JOBS   ?= 1
LAUNCHER ?=
SLURM_ARGS ?=
export OMP_NUM_THREADS ?= 2

.PHONY: install test test-slow demo small bench ablations clean

# Headless rendering (moderngl over EGL) needs Mesa's EGL; install it where missing (Debian).
# Without it the renderer falls back to embree ray casting (pip only), so failure is not fatal.
EGL_PKGS := libegl1 libegl-mesa0 libgl1-mesa-dri libgl1

$(VENV)/.installed: pyproject.toml
	@if ! ldconfig -p 2>/dev/null | grep -q libEGL_mesa; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Mesa EGL: $(EGL_PKGS)"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(EGL_PKGS)) \
	      || echo "warning: could not install Mesa EGL; rendering will use the embree fallback"; \
	  else echo "note: Mesa EGL not found and not root; rendering will use the embree fallback"; fi; \
	fi
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip setuptools wheel
	# torch first and pinned: an unpinned resolve would pull a multi-GB CUDA build.
	$(PIP) install -q --no-compile "$(TORCH)"
	$(PIP) install -q --no-compile -e ".[test]"
	# byte-compiled afterwards on every core (pip compiles one file at a time: 25 s of torch's alone)
	$(PY) -m compileall -q -j 0 $(VENV)/lib > /dev/null || true
	@$(PY) -c "import sphpose_cli, torch; print('sphpose installed; torch', torch.__version__)"
	@touch $@

install: $(VENV)/.installed

test: install
	$(PY) -m pytest -q -n 2 --dist loadfile

test-slow: install
	$(PY) -m pytest -q -m slow

demo: install
	$(PY) scripts/demo.py

# the small profile end to end (~2.5 h on 2 cores: training ~2 h 5 min, the test passes ~25 min): render, train,
# infer, score -> results/small
small: install
	$(PY) scripts/demo.py --profile small

bench: install
	$(PY) scripts/bench.py

ablations: install
	$(VENV)/bin/sphpose ablate --suite all --profile $(PROFILE) $(if $(DATA),--data $(DATA)) --jobs $(JOBS) \
	  $(if $(LAUNCHER),--launcher $(LAUNCHER)) $(SLURM_ARGS)

clean:
	rm -rf $(VENV) .pytest_cache runs
