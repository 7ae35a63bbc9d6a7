# The two commands of the README. Each creates .venv/ first when it is missing.
.PHONY: demo test lint env

env:
	@bash scripts/setup_env.sh

demo: env
	.venv/bin/snn-deploy demo

test: env
	.venv/bin/ruff check snn_deploy tests scripts
	.venv/bin/ruff format --check snn_deploy tests scripts
	.venv/bin/python -m pytest -q

lint: env
	.venv/bin/ruff format snn_deploy tests scripts
	.venv/bin/ruff check --fix snn_deploy tests scripts
