#!/usr/bin/env bash
# One-time set-up on a fresh machine: a Python 3.12 venv in .venv with the project and its dev extras.
# Idempotent: re-running only re-checks the install. Usage: bash scripts/setup.sh [extra,extra...]
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS="${1:-dev}"

find_python312() {
  if command -v python3.12 >/dev/null 2>&1 && python3.12 -c 'import venv' 2>/dev/null; then
    command -v python3.12; return
  fi
  if command -v pyenv >/dev/null 2>&1 || [ -d "${PYENV_ROOT:-$HOME/.pyenv}" ]; then
    local root; root="$(pyenv root 2>/dev/null || echo "${PYENV_ROOT:-$HOME/.pyenv}")"
    local cand; cand="$(ls -d "$root"/versions/3.12*/bin/python 2>/dev/null | sort -V | tail -n 1 || true)"
    if [ -n "$cand" ]; then echo "$cand"; return; fi
  fi
  echo "error: Python 3.12 not found (neither python3.12 on PATH nor a pyenv 3.12.x). lerobot 0.6.1 needs >= 3.12:" \
       "install it (e.g. 'pyenv install 3.12') and re-run." >&2
  exit 1
}

if [ ! -x .venv/bin/python ]; then
  PY="$(find_python312)"
  echo "[setup] creating .venv with $PY"
  "$PY" -m venv .venv
fi
# pip's own output goes to a log (hundreds of lines on a first install); its tail is shown if it fails.
PIP_LOG=.venv/setup-pip.log
pip_logged() {
  if ! .venv/bin/python -m pip "$@" >>"$PIP_LOG" 2>&1; then
    echo "[setup] pip $* failed; last lines of $PIP_LOG:" >&2
    tail -n 40 "$PIP_LOG" >&2
    exit 1
  fi
}
: >"$PIP_LOG"
pip_logged install -q --upgrade pip
echo "[setup] installing lerobot_policy_affordtraj[$EXTRAS] (first run downloads torch, ~3 GB; pip log: $PIP_LOG)"
pip_logged install -q --progress-bar off -e ".[$EXTRAS]"
echo "[setup] pip check: $(.venv/bin/python -m pip check 2>&1 | tail -n 1)"
.venv/bin/python -c "import lerobot_policy_affordtraj, lerobot; print('[setup] ok: lerobot', lerobot.__version__)"
