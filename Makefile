# The two commands of the README: `make demo` and `make test`. Both set up .venv when missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint install browser cxx bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/visual-odom demo

# The viewer's tests drive Debian's Chromium (never a downloaded browser).
browser:
	@test -x /usr/bin/chromium || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; }

# Types and lint fail the build like a test does.
lint: $(STAMP)
	$(BIN)/ruff check src tests bench
	$(BIN)/mypy

# C++ exercises: Debian's g++ and OpenCV (the ROS 2 side comes from the wheels in .venv).
cxx:
	@{ command -v g++ >/dev/null && command -v pkg-config >/dev/null && pkg-config --exists opencv4; } || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq g++ pkg-config libopencv-dev; }

test: $(STAMP) browser cxx lint
	$(BIN)/python -m pytest -q

bench: $(STAMP) cxx
	$(BIN)/python bench/transport.py
	$(BIN)/python bench/vo.py
	$(BIN)/python bench/viewer.py
	$(BIN)/python bench/cpp.py
	$(BIN)/python bench/eval.py --grade

clean:
	rm -rf $(VENV) build src/*.egg-info
