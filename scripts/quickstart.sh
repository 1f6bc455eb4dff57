#!/usr/bin/env bash
# The main job on an embedded default. Until the ManiSkill3 PushCube quickstart lands (issue #4) this is
# the synthetic end-to-end run: dataset -> lerobot-train (affordtraj, small preset; full vs dp3) ->
# reload -> held-out action error. Extra args go to examples/synthetic_quickstart.py.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev
exec .venv/bin/python examples/synthetic_quickstart.py "$@"
