#!/usr/bin/env bash
# Installs every Debian 12 package dsmloop needs to build, test and benchmark.
# Safe to run as root on a fresh machine; waits for a busy apt/dpkg lock; a no-op when all is there.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config
  libopencv-dev zlib1g-dev libeigen3-dev libceres-dev libtbb-dev libyaml-cpp-dev
  nlohmann-json3-dev libcli11-dev libfmt-dev libspdlog-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3-numpy python3-matplotlib
  visp-images-data
  parallel
  libcpp-httplib-dev libjs-three  # the viewer's server and three.js (docs/view.md)
  chromium                         # the viewer's test in a real (headless) browser
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
APT_OPTS=(-o DPkg::Lock::Timeout=600 -y -q)
echo "install_deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get "${APT_OPTS[@]}" update
$SUDO apt-get "${APT_OPTS[@]}" install --no-install-recommends "${missing[@]}"
