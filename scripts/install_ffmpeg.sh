#!/usr/bin/env bash
# FFmpeg's shared libraries, so that torchcodec (LeRobot's default video decoder) loads instead of LeRobot
# logging torchcodec's load failure (a page of OSError text) every time a dataset opens and falling back to
# pyav. Debian 12 ships FFmpeg 5.1 (torchcodec supports 4-8). Idempotent; needs root (or sudo) to install.
# SKIP_SYSTEM_PACKAGES=1 skips it (LeRobot then decodes with pyav, as before).
set -euo pipefail
PACKAGES="libavutil57 libavcodec59 libavformat59 libavdevice59 libavfilter8 libswscale6 libswresample4"
if [ "${SKIP_SYSTEM_PACKAGES:-0}" = 1 ]; then
  echo "[ffmpeg] SKIP_SYSTEM_PACKAGES=1: not installing $PACKAGES"; exit 0
fi
if ldconfig -p 2>/dev/null | grep -Eq 'libavdevice\.so\.(5[6-9]|6[0-9])'; then
  echo "[ffmpeg] FFmpeg shared libraries present"; exit 0
fi
if ! command -v apt-get >/dev/null 2>&1 || ! grep -qs '^VERSION_CODENAME=bookworm' /etc/os-release; then
  echo "[ffmpeg] install FFmpeg 4-8 shared libraries with your distribution's tools (optional: torchcodec" \
       "then loads; without them LeRobot falls back to pyav)"; exit 0
fi
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
echo "[ffmpeg] installing (apt, --no-install-recommends): $PACKAGES"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $PACKAGES >/dev/null
echo "[ffmpeg] installed FFmpeg $(dpkg-query -W -f='${Version}' libavutil57)"
