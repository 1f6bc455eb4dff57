#!/usr/bin/env bash
# System libraries of the `robots` extra: pyrealsense2's wheel links the system libusb-1.0 (Debian package
# libusb-1.0-0); without it `import pyrealsense2` fails. Idempotent; needs root (or sudo) only to install.
# SKIP_SYSTEM_PACKAGES=1 skips it (then install libusb-1.0 yourself for the real-arm extra).
set -euo pipefail
if [ "${SKIP_SYSTEM_PACKAGES:-0}" = 1 ]; then
  echo "[robot-deps] SKIP_SYSTEM_PACKAGES=1: not installing libusb-1.0-0"; exit 0
fi
if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "[robot-deps] libusb-1.0 present"; exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "[robot-deps] install libusb-1.0 with your distribution's tools (pyrealsense2 needs it)"; exit 0
fi
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
echo "[robot-deps] installing (apt): libusb-1.0-0"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0
echo "[robot-deps] installed libusb-1.0-0"
