#!/usr/bin/env bash
# The main job on the embedded default: the ManiSkill3 PushCube quickstart. Set-up (CPU rendering on
# Debian without a GPU, .venv with the dev + sim extras), then `affordtraj-quickstart`: scripted demos ->
# LeRobotDataset -> affordance memory -> lerobot-train (affordtraj, small preset) -> lerobot-eval on 50
# held-out seeds -> success rate with a 95 % interval, videos and a plot under outputs/quickstart/.
# Extra args go to affordtraj-quickstart (e.g. --conditioning=dp3 for the DP3 baseline).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_cpu_rendering.sh
# FFmpeg's libraries, so torchcodec loads (LeRobot otherwise logs its load failure at every dataset open).
bash scripts/install_ffmpeg.sh
bash scripts/setup.sh dev,sim
exec .venv/bin/affordtraj-quickstart "$@"
