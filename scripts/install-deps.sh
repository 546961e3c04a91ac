#!/usr/bin/env bash
# Installs atnet's build dependencies from Debian's archive. Idempotent: when every package is
# already present it does nothing (no apt-get update, no network).
set -euo pipefail

packages=(
  build-essential cmake
  libeigen3-dev
  libsuitesparse-dev
  libceres-dev
  libgtest-dev
  libbenchmark-dev
  # The map service (atnet serve): HTTP and the JSON of its requests.
  libcpp-httplib-dev nlohmann-json3-dev pkg-config
  # The viewer's test in a real browser: headless Chromium driven through Selenium.
  chromium chromium-driver python3-selenium
  # The Python package (python/): bindings, numpy arrays, its tests, batch solving on Dask.
  python3-dev pybind11-dev python3-numpy python3-pytest python3-distributed
)
if [[ "${ATNET_FUZZ:-0}" == 1 ]]; then
  packages+=(clang libclang-rt-14-dev)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  exit 0
fi

echo "install-deps: installing ${missing[*]}" >&2
sudo_cmd=()
if [[ $(id -u) -ne 0 ]]; then
  sudo_cmd=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
