#!/usr/bin/env bash
# Installs the Vulkan loader and Mesa lavapipe (CPU Vulkan) from bookworm-backports.
# Mesa 25.0.7 there is ~2x faster than bookworm's 22.3.6 on our kernels and has no
# 65,535-iteration loop cut per shader invocation.
set -euo pipefail
if [ -f /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] && dpkg -s mesa-vulkan-drivers 2>/dev/null | grep -q '^Version: 25'; then
  echo "lavapipe (Mesa 25) already installed"; exit 0
fi
export DEBIAN_FRONTEND=noninteractive
if ! grep -rqs bookworm-backports /etc/apt/sources.list /etc/apt/sources.list.d/; then
  cat > /etc/apt/sources.list.d/bookworm-backports.sources <<'SRC'
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
fi
apt-get update -qq
apt-get install -y -qq libvulkan1 vulkan-tools >/dev/null || apt-get install -y -qq libvulkan1 >/dev/null
apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers >/dev/null
dpkg -s mesa-vulkan-drivers | grep '^Version'
