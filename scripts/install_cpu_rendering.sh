#!/usr/bin/env bash
# CPU rendering for SAPIEN / ManiSkill3 on Debian 12 machines without a GPU.
# SAPIEN needs Vulkan descriptor-indexing features that Debian 12's Mesa 22.3 llvmpipe lacks; Mesa 25 from
# bookworm-backports has them. With an NVIDIA GPU (its Vulkan driver installed) nothing is needed: this
# script then does nothing. Idempotent. Needs root (or sudo) and access to the Debian package mirror.
# SKIP_SYSTEM_PACKAGES=1 skips it (nothing on the system is changed; SAPIEN needs Mesa >= 23 or a GPU).
set -euo pipefail

if [ "${SKIP_SYSTEM_PACKAGES:-0}" = 1 ]; then
  echo "[cpu-rendering] SKIP_SYSTEM_PACKAGES=1: not adding bookworm-backports, not installing mesa-vulkan-drivers"; exit 0
fi
if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then
  echo "[cpu-rendering] NVIDIA GPU present: nothing to install"; exit 0
fi
if [ ! -r /etc/os-release ] || ! grep -q '^VERSION_CODENAME=bookworm' /etc/os-release; then
  echo "[cpu-rendering] not Debian 12 (bookworm): install Mesa >= 23 (mesa-vulkan-drivers) with your" \
       "distribution's tools; SAPIEN fails on older llvmpipe with ErrorFeatureNotPresent"; exit 0
fi
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi

have_mesa_major() {
  dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | sed -E 's/^([0-9]+:)?([0-9]+).*/\2/'
}
major="$(have_mesa_major || true)"
if [ -n "$major" ] && [ "$major" -ge 23 ] && dpkg-query -W libvulkan1 >/dev/null 2>&1; then
  echo "[cpu-rendering] mesa-vulkan-drivers $major.x already installed"; exit 0
fi

echo "[cpu-rendering] will add bookworm-backports (if absent) and install mesa-vulkan-drivers libvulkan1 from it"
# Add bookworm-backports next to the machine's existing Debian source (same URIs and keyring).
if ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
  uri="$(grep -rhs '^URIs:' /etc/apt/sources.list.d/*.sources | grep -v security | head -n1 | awk '{print $2}')"
  key="$(grep -rhs '^Signed-By:' /etc/apt/sources.list.d/*.sources | head -n1 | awk '{print $2}')"
  uri="${uri:-http://deb.debian.org/debian}"; key="${key:-/usr/share/keyrings/debian-archive-keyring.gpg}"
  echo "[cpu-rendering] adding bookworm-backports ($uri)"
  printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: %s\n' "$uri" "$key" \
    | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.sources >/dev/null
fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1
echo "[cpu-rendering] installed mesa-vulkan-drivers $(have_mesa_major).x"
