# The two commands of the README. Each creates .venv/ (CPython 3.10, with Lava) first when it is
# missing. `make test-core` runs the suite on the core without Lava, in .venv-core312/ (CPython 3.12;
# `make test-core CORE=3.13` for .venv-core313/ on 3.13).
.PHONY: demo test test-core lint env env-core

CORE ?= 3.12
CORE_VENV := .venv-core$(subst .,,$(CORE))

env:
	@bash scripts/setup_env.sh

env-core:
	@bash scripts/setup_env_core.sh $(CORE)

demo: env
	.venv/bin/snn-deploy demo

test: env
	.venv/bin/ruff check snn_deploy tests scripts
	.venv/bin/ruff format --check snn_deploy tests scripts
	.venv/bin/python -m pytest -q
	@echo "[test] the emulator's torch paths again, with the native kernels disabled"
	SNN_DEPLOY_NO_NATIVE=1 .venv/bin/python -m pytest -q -m "not lava" tests/emulator tests/netx tests/verify tests/runtime

test-core: env-core
	$(CORE_VENV)/bin/python -m pytest -q -rs

lint: env
	.venv/bin/ruff format snn_deploy tests scripts
	.venv/bin/ruff check --fix snn_deploy tests scripts
