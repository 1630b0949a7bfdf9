#!/usr/bin/env bash
# The wheels the extension bundles (blender_manifest.toml, `wheels = [...]`): HiGHS (highspy) for
# Blender's Python 3.11 on every platform the manifest lists, at the version pinned in
# requirements-dev.txt, downloaded from the package index into wheels/.
#
#     scripts/fetch_wheels.sh [PYTHON]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${1:-.venv/bin/python}
SPEC=$(grep -E '^highspy==' requirements-dev.txt)
mkdir -p wheels
for platform in manylinux_2_28_x86_64 manylinux_2_28_aarch64 macosx_10_9_x86_64 macosx_11_0_arm64 \
                win_amd64; do
  "$PY" -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.11 \
    --implementation cp --abi cp311 --platform "$platform" --dest wheels "$SPEC"
done
