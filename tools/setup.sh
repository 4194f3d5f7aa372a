#!/usr/bin/env bash
# Idempotent setup for dom, called by `make run` and `make test`:
#   1. .venv with the project installed editable (+ dev extras); torch==2.13.0 first if no torch is there;
#   2. a Vulkan renderer SAPIEN can use: on a machine with no usable GPU renderer, Mesa lavapipe >= 24.3
#      (mesa-vulkan-drivers, libvulkan1) from Debian bookworm-backports, added as its own sources file;
#   3. CHOLMOD for the FEM's linear solves: Debian's SuiteSparse and serial OpenBLAS (libsuitesparse-dev,
#      libopenblas0-serial, as root), then the `cholmod` extra (scikit-sparse, compiled against them). Where
#      that cannot be installed the FEM solves with SciPy's SuperLU, about twice as slow (docs/softbody.md).
#   4. the real bridge's extra (dom[real]: ur-rtde, pyrealsense2) and Debian's libusb-1.0-0 under pyrealsense2
#      (as root), so that the tests run its camera path through the real library (docs/real.md). Where
#      pyrealsense2 cannot import those tests skip; DOM_REAL=1 makes that an error, DOM_REAL=0 skips the extra.
# A second run finds everything in place and says so. DOM_VENV overrides the venv path.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
venv=${DOM_VENV:-.venv}
py="$venv/bin/python"
stamp="$venv/.dom-setup"
real=${DOM_REAL:-auto}
want=$( (cat pyproject.toml tools/setup.sh; echo "real: $real") | sha256sum | cut -c1-16)
say() { echo "dom setup: $*"; }

# pip, minus the noise of this machine's local index ("WARNING: Location ... is ignored"); keeps pip's status.
pip_install() { "$py" -m pip install -q "$@" 2> >(grep -v "^WARNING: Location" >&2); }
render_ok() { "$py" -c "import sys, dom_tasks.vulkan as v; sys.exit(v.main())"; }

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && render_ok >/dev/null 2>&1; then
  say "already set up ($venv, renderer usable): nothing to do"
  exit 0
fi

start=$SECONDS
if [ ! -x "$py" ]; then
  say "creating $venv"
  python3 -m venv "$venv"
fi
if ! "$py" -c "import torch" >/dev/null 2>&1; then
  say "no torch in $venv: installing torch==2.13.0"
  pip_install torch==2.13.0
fi
say "installing dom (editable, dev extras)"
pip_install -e ".[dev]"
if [ "$real" != 0 ]; then
  say "installing the real bridge's extra (dom[real]: ur-rtde, pyrealsense2)"
  pip_install -e ".[dev,real]"
  if ! "$py" -c "import pyrealsense2" >/dev/null 2>&1; then
    if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
      say "installing libusb-1.0-0 (pyrealsense2 imports only with it)"
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
    fi
    if ! "$py" -c "import pyrealsense2" >/dev/null 2>&1; then
      say "pyrealsense2 does not import (as root: apt-get install libusb-1.0-0): its tests skip" >&2
      [ "$real" != 1 ] || exit 1
    fi
  fi
fi

mesa_ok() {
  local v
  v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null) || return 1
  dpkg --compare-versions "$v" ge 24.3 && [ -f /usr/share/vulkan/icd.d/lvp_icd.json ]
}

if render_ok; then
  :
elif mesa_ok; then
  say "lavapipe is installed but SAPIEN still cannot render: see the message above" >&2
  exit 1
elif [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  say "no usable Vulkan renderer. Install Mesa's lavapipe >= 24.3 as root, e.g. on Debian 12:" >&2
  say "  add bookworm-backports, then: apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1" >&2
  say "(or run on a host with an NVIDIA GPU and its Vulkan driver), then run this again." >&2
  exit 1
else
  list=/etc/apt/sources.list.d/dom-bookworm-backports.sources
  if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
    say "adding Debian bookworm-backports in $list"
    printf '%s\n' "Types: deb" "URIs: http://deb.debian.org/debian" "Suites: bookworm-backports" \
      "Components: main" "Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg" > "$list"
  fi
  say "installing Mesa lavapipe (mesa-vulkan-drivers, libvulkan1) from bookworm-backports"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
  render_ok
fi
cholmod_ok() { "$py" -c "import sksparse.cholmod" >/dev/null 2>&1; }
apt_install() {
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null 2>&1 \
    || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null; }
}
if ! cholmod_ok; then
  if [ ! -f /usr/include/suitesparse/cholmod.h ] && [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    say "installing SuiteSparse and serial OpenBLAS (libsuitesparse-dev, libopenblas0-serial) for CHOLMOD"
    apt_install libsuitesparse-dev libopenblas0-serial
  fi
  if [ -f /usr/include/suitesparse/cholmod.h ]; then
    say "installing the cholmod extra (scikit-sparse)"
    pip_install -e ".[dev,cholmod]"
  else
    say "no SuiteSparse headers (libsuitesparse-dev, needs root): the FEM solves with SciPy's SuperLU (slower)"
  fi
fi
echo "$want" > "$stamp"
say "done in $((SECONDS - start)) s"
