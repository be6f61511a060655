#!/usr/bin/env bash
# Installs the Vulkan loader and Mesa lavapipe (CPU Vulkan) from bookworm-backports.
# Mesa 25.0.7 there is ~2x faster than bookworm's 22.3.6 on our kernels and has no
# 65,535-iteration loop cut per shader invocation.
# The backports entry reuses the mirror of the machine's own Debian sources (its
# `URIs:` line, or the `deb` line of a one-line-style list): this script names no host.
set -euo pipefail
if [ -f /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] && dpkg -s mesa-vulkan-drivers 2>/dev/null | grep -q '^Version: 25'; then
  echo "lavapipe (Mesa 25) already installed"; exit 0
fi
export DEBIAN_FRONTEND=noninteractive
if ! grep -rqs bookworm-backports /etc/apt/sources.list /etc/apt/sources.list.d/; then
  # The first URI that serves the main `bookworm` suite (not -security).
  mirror=""
  if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    mirror=$(awk '/^URIs:/ {u=$2} /^Suites:/ && / bookworm( |$)/ && u !~ /security/ {print u; exit}' \
      /etc/apt/sources.list.d/debian.sources)
  fi
  if [ -z "$mirror" ] && [ -f /etc/apt/sources.list ]; then
    mirror=$(awk '$1 == "deb" && $3 == "bookworm" && $2 !~ /security/ {print $2; exit}' /etc/apt/sources.list)
  fi
  if [ -z "$mirror" ]; then
    echo "error: no Debian bookworm mirror found in /etc/apt/sources.list.d/debian.sources or /etc/apt/sources.list" >&2
    exit 1
  fi
  cat > /etc/apt/sources.list.d/bookworm-backports.sources <<SRC
Types: deb
URIs: $mirror
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
fi
apt-get update -qq
apt-get install -y -qq libvulkan1 vulkan-tools >/dev/null || apt-get install -y -qq libvulkan1 >/dev/null
apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers >/dev/null
dpkg -s mesa-vulkan-drivers | grep '^Version'
