#!/usr/bin/env bash
# The project's test command: set up (if needed) and run the whole test suite. Extra args go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
# The ManiSkill3 tests render on the CPU: Mesa >= 23 llvmpipe on Debian 12 (no-op elsewhere / with a GPU).
bash scripts/install_cpu_rendering.sh
# FFmpeg's libraries, so torchcodec loads (LeRobot otherwise logs its load failure at every dataset open).
bash scripts/install_ffmpeg.sh
# The real-arm tests import pyrealsense2, which needs the system libusb-1.0.
bash scripts/install_robot_deps.sh
bash scripts/setup.sh dev,sim,robots,viz
# Lint first (seconds): formatting, ruff's rules, and the import direction between the layers (pyproject.toml).
.venv/bin/ruff format --check --quiet . || { echo "[test] ruff format would change files: run .venv/bin/ruff format ." >&2; exit 1; }
.venv/bin/ruff check --quiet .
.venv/bin/lint-imports --no-cache >.venv/lint-imports.log 2>&1 || { cat .venv/lint-imports.log >&2; exit 1; }
echo "[test] lint: ruff format, ruff check and the import contracts pass"
exec .venv/bin/python -m pytest -q "$@"
