#!/usr/bin/env bash
# The wheels the extension bundles (blender_manifest.toml, `wheels = [...]`): HiGHS (highspy) at
# the version pinned in requirements-dev.txt, for every platform the manifest lists and for
# Python 3.11 (Blender 4.2-5.0 builds from blender.org) and 3.13 (Linux distributions' Blender
# 4.3+, the GUI test's); Blender installs the one that matches. Downloaded from the package index
# into wheels/.
#
#     scripts/fetch_wheels.sh [PYTHON]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${1:-.venv/bin/python}
SPEC=$(grep -E '^highspy==' requirements-dev.txt)
mkdir -p wheels
for version in 3.11 3.13; do
  abi="cp${version/./}"
  for platform in manylinux_2_28_x86_64 manylinux_2_28_aarch64 macosx_10_13_x86_64 \
                  macosx_11_0_arm64 win_amd64; do
    "$PY" -m pip download --quiet --no-deps --only-binary=:all: --python-version "$version" \
      --implementation cp --abi "$abi" --platform "$platform" --dest wheels "$SPEC"
  done
done
