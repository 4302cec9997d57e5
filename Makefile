# Two commands do all the set-up on a fresh machine with Python 3 and pip:
#   make demo   installs demshade in .venv and shades the bundled sample DEM
#   make test   installs the test extras in .venv, lints (ruff) and runs the whole suite
#   (both also compile the kernels ahead of time where a C compiler is present)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

$(BIN)/demshade: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

# The kernels compiled ahead of time (demshade/kernels/build.py; needs a C compiler): a run
# then loads no Numba. Rebuilt when a kernel changes; without a compiler the JIT runs them.
KERNELS := $(wildcard demshade/kernels/*.py) demshade/kernels/signatures.json
AOT     := demshade/kernels/_aot.json

$(AOT): $(BIN)/demshade $(KERNELS)
	$(BIN)/python -m demshade.kernels.build || echo "make: kernels not compiled ahead of time; Numba's JIT runs them"

install: $(BIN)/demshade $(AOT)

demo: install
	mkdir -p out
	$(BIN)/demshade shade sample_data/jacksboro_srtm3.tif -o out/jacksboro_shadow.tif \
		--quicklook out/jacksboro_shadow.png \
		--azimuth 315 --altitude 10 --overwrite -v

test: install
	$(BIN)/ruff check demshade tests bench
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python -m pip install --quiet -e ".[bench]"
	$(BIN)/python bench/accuracy.py
	$(BIN)/python bench/speed.py

.PHONY: install demo test bench
