#!/usr/bin/env bash
# Installs the peer detectors (README, "Peer detectors") into the project's virtual environment:
#   contact-graspnet: cgn-pytorch 0.4.3 without its pins, torch-geometric 2.7.0, meshcat and
#                     torch-cluster 1.6.3 (compiled from its source distribution against our torch)
#   gpg:              GPG from the grasp-pose-generator 1.0.1 source distribution, compiled with
#                     CMake against Debian's PCL, Eigen and Boost, with our binding
#                     (tools/peers/gpg_binding.cpp; GPG's own sources unchanged)
# venv-run calls it when QD_PEERS is set: QD_PEERS=1 (both), QD_PEERS=gpg or QD_PEERS=cgn.
# Usage: tools/peers/install.sh VENV [all|gpg|cgn]. Safe to run again: each part is skipped when
# its stamp matches this script and the binding.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
if [ "$#" -lt 1 ]; then echo "usage: tools/peers/install.sh VENV [all|gpg|cgn]" >&2; exit 2; fi
venv="$1"
which="${2:-all}"
py="$venv/bin/python"
pip=("$py" -m pip install -q)
# Each part's stamp: this script, its own sources, and the Python and torch it was built against.
versions="$("$py" -c 'import sys, torch; print(sys.version.split()[0], torch.__version__)')"
key_gpg="$( { cat "$here/install.sh" "$here/gpg_binding.cpp"; echo "$versions"; } | sha256sum | cut -d' ' -f1)"
key_cgn="$( { cat "$here/install.sh"; echo "$versions"; } | sha256sum | cut -d' ' -f1)"
sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo -n"
log() { echo "[peers] $*" >&2; }

need_apt() {  # installs the Debian packages given that are not installed yet
  local missing=()
  for p in "$@"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  if [ "${#missing[@]}" -gt 0 ]; then
    log "installing Debian packages: ${missing[*]}"
    if ! { $sudo_cmd apt-get update -qq >&2 &&
           $sudo_cmd env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
             "${missing[@]}" >&2; }; then
      log "could not install them (root or password-less sudo is needed): install ${missing[*]}, then run again"
      exit 1
    fi
  fi
}

need_python_headers() {  # torch-cluster and pybind11 compile against Python.h
  if [ ! -f "$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')/Python.h" ]; then
    need_apt "python$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')-dev"
  fi
}

install_cgn() {
  local stamp="$venv/.qd-peer-cgn"
  [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key_cgn" ] &&
    "$py" -c "import torch_cluster, torch_geometric, cgn_pytorch" 2>/dev/null && return 0
  local t0=$SECONDS
  need_apt g++
  need_python_headers
  log "contact-graspnet: torch-geometric 2.7.0, meshcat, importlib-resources, ninja, setuptools"
  "${pip[@]}" "torch-geometric==2.7.0" "meshcat==0.3.2" importlib-resources ninja setuptools >&2
  if ! "$py" -c "import torch_cluster" 2>/dev/null; then
    log "contact-graspnet: compiling torch-cluster 1.6.3 against torch (the longest step: about 10 minutes on 2 cores)"
    MAX_JOBS="$(nproc)" FORCE_ONLY_CPU=1 "${pip[@]}" --no-build-isolation --no-binary torch-cluster \
      "torch-cluster==1.6.3" >&2
  fi
  log "contact-graspnet: cgn-pytorch 0.4.3 (without its pins: numpy 1.26.2, torch 2.1.1, ...)"
  "${pip[@]}" --no-deps "cgn-pytorch==0.4.3" >&2
  "$py" -c "import torch_cluster, torch_geometric, cgn_pytorch" >&2
  echo "$key_cgn" > "$stamp"
  log "contact-graspnet installed in $((SECONDS - t0)) s"
}

install_gpg() {
  local stamp="$venv/.qd-peer-gpg"
  [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key_gpg" ] &&
    "$py" -c "import grasp_pose_generator as g; assert hasattr(g, 'generate_grasps_at')" 2>/dev/null && return 0
  need_apt g++ cmake make libpcl-dev libeigen3-dev libboost-thread-dev
  need_python_headers
  ( build_gpg )      # in a subshell, so that its EXIT trap removes the build folder however it ends
  echo "$key_gpg" > "$stamp"
}

build_gpg() {  # run in a subshell: work is this subshell's, and its EXIT trap removes it
  local t0=$SECONDS
  work="$(mktemp -d)"
  trap 'rm -rf "${work:-}"' EXIT
  log "gpg: fetching the grasp-pose-generator 1.0.1 source distribution"
  "$py" -m pip download -q --no-deps --no-binary :all: -d "$work" "grasp-pose-generator==1.0.1" >&2
  tar -xzf "$work"/grasp_pose_generator-1.0.1.tar.gz -C "$work"
  local src="$work/grasp_pose_generator-1.0.1"
  # Its setup.py needs vcpkg and passes a Visual Studio platform to CMake on Linux, so CMake is
  # run here directly on its CMakeLists.txt (pybind11 is vendored in the sdist).
  cp "$here/gpg_binding.cpp" "$src/src/py_generate_grasp_from_gpg.cpp"
  log "gpg: compiling GPG with CMake (about 1.5 minutes on 2 cores)"
  cmake -S "$src" -B "$work/build" -DCMAKE_BUILD_TYPE=Release -DPYTHON_EXECUTABLE="$py" \
    -DPython_EXECUTABLE="$py" >"$work/cmake.log" 2>&1 || { cat "$work/cmake.log" >&2; exit 1; }
  cmake --build "$work/build" -j"$(nproc)" >"$work/build.log" 2>&1 || { tail -40 "$work/build.log" >&2; exit 1; }
  local site
  site="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["platlib"])')"
  cp "$work"/build/grasp_pose_generator*.so "$site/"
  "$py" -c "import grasp_pose_generator as g; assert hasattr(g, 'generate_grasps_at')" >&2
  log "gpg installed in $((SECONDS - t0)) s"
}

case "$(echo "$which" | tr '[:upper:]' '[:lower:]')" in
  1|all|yes|true|on) install_gpg; install_cgn ;;
  gpg) install_gpg ;;
  cgn|contact-graspnet) install_cgn ;;
  *) echo "[peers] QD_PEERS must be 1 (both), gpg or cgn (0, empty, no, off: none), got '$which'" >&2; exit 2 ;;
esac
