# The two commands of the README. Each creates .venv/ (CPython 3.10, with Lava) first when it is
# missing. `make test-core` runs the suite on the core without Lava, in .venv-core312/ (CPython 3.12).
.PHONY: demo test test-core lint env env-core

env:
	@bash scripts/setup_env.sh

env-core:
	@bash scripts/setup_env_core.sh 3.12

demo: env
	.venv/bin/snn-deploy demo

test: env
	.venv/bin/ruff check snn_deploy tests scripts
	.venv/bin/ruff format --check snn_deploy tests scripts
	.venv/bin/python -m pytest -q

test-core: env-core
	.venv-core312/bin/python -m pytest -q -rs

lint: env
	.venv/bin/ruff format snn_deploy tests scripts
	.venv/bin/ruff check --fix snn_deploy tests scripts
