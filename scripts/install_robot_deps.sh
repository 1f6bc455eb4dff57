#!/usr/bin/env bash
# System libraries of the `robots` extra: pyrealsense2's wheel links the system libusb-1.0 (Debian package
# libusb-1.0-0); without it `import pyrealsense2` fails. Idempotent; needs root (or sudo) only to install.
set -euo pipefail
if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "[robot-deps] libusb-1.0 present"; exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "[robot-deps] install libusb-1.0 with your distribution's tools (pyrealsense2 needs it)"; exit 0
fi
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0
echo "[robot-deps] installed libusb-1.0-0"
