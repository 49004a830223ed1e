#!/usr/bin/env bash
# Sets everything up on a Debian 12 machine (as root) and then runs one thing:
#   bash tools/setup.sh run [key=value ...]   the main job: the small study sweeps/reach-hard-small.toml
#                                             (hands sweep, keys such as jobs= dir= go to it), then its report
#   bash tools/setup.sh test                  the test suite (ctest)
#   bash tools/setup.sh build                 only install + configure + build
#   bash tools/setup.sh sanitize              the fast suite (ctest -LE 'learning|slurm|perf') built with
#                                             AddressSanitizer + UndefinedBehaviorSanitizer (the debug
#                                             preset, build/debug); ~1 hour on 2 cores, not part of CI
# "Sets up" = installs the Debian packages below if any is missing, configures and builds the
# release preset with CMake. Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(g++ cmake ninja-build pkg-config libmujoco-dev libosmesa6-dev libeigen3-dev libtbb-dev
          libbenchmark-dev libgtest-dev libpng-dev nlohmann-json3-dev
          libplplot-dev plplot-driver-cairo fonts-dejavu-core)
# Sweep files (TOML), and a real one-node Slurm for the `slurm` ctest case (hands sweep backend=slurm).
packages+=(libtomlplusplus-dev slurm-wlm munge)
# The Python module (`import hands`, docs/python.md) and its pytest suite, for /usr/bin/python3.
packages+=(python3 python3-dev pybind11-dev python3-numpy python3-pytest)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

what="${1:-run}"
shift || true
if [ "$what" = sanitize ]; then
  # The debug preset: -O0 -g with ASan + UBSan (CMakePresets.json); leaks are not checked (the
  # test binaries' static tables and TBB's workers are reported otherwise).
  cmake --preset debug > build-configure.log 2>&1 || { cat build-configure.log; exit 1; }
  rm -f build-configure.log
  cmake --build --preset debug -j "$(nproc)"
  export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  exec ctest --test-dir build/debug -LE 'learning|slurm|perf' -j "$(nproc)" --output-on-failure "$@"
fi

cmake --preset release > build-configure.log 2>&1 || { cat build-configure.log; exit 1; }
rm -f build-configure.log
cmake --build --preset release -j "$(nproc)"

# `import hands` for Debian's /usr/bin/python3 (the interpreter whose numpy the module is built
# for): a .pth file in its site directory naming this checkout's build tree.
if [ -d build/release/python/hands ] && [ -x /usr/bin/python3 ]; then
  site="$(/usr/bin/python3 -c 'import site; print(site.getsitepackages()[0])')"
  if mkdir -p "$site" 2>/dev/null && echo "$PWD/build/release/python" > "$site/hands.pth" 2>/dev/null; then
    echo "setup: /usr/bin/python3 imports hands from $PWD/build/release/python ($site/hands.pth)"
  else
    echo "setup: not root: use PYTHONPATH=$PWD/build/release/python /usr/bin/python3" >&2
  fi
fi

case "$what" in
  run)
    # The main job is a small study that shows the paper's point (README "The main job"): a local
    # sweep, then `hands report`, which prints the table and names the figures.
    sweep_dir=runs/reach-hard-small
    for a in "$@"; do case "$a" in dir=*) sweep_dir="${a#dir=}" ;; esac; done
    ./build/release/hands sweep file=sweeps/reach-hard-small.toml "$@"
    exec ./build/release/hands report dir="$sweep_dir" ;;
  test) exec ctest --preset release -j "$(nproc)" "$@" ;;
  build) ;;
  *) echo "usage: bash tools/setup.sh run|test|build|sanitize" >&2; exit 2 ;;
esac
