# egsm developer targets. The README's two commands are `bash scripts/demo.sh` (main job) and
# `bash scripts/test.sh` (whole test suite); these targets are shortcuts.
SHELL := /bin/bash
PY := .venv/bin/python

.PHONY: setup test demo lint bench package clean

setup:
	bash scripts/setup.sh

test:
	bash scripts/test.sh

demo:
	bash scripts/demo.sh

lint: setup
	.venv/bin/ruff check .

bench: setup
	@if [ -f bench/run_all.py ]; then $(PY) bench/run_all.py; \
	else echo "bench: bench/run_all.py does not exist yet"; fi

package:
	bash scripts/package.sh dist

clean:
	rm -rf dist build .pytest_cache .ruff_cache
