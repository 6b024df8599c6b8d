#!/usr/bin/env bash
# Installs what the browser tests need and the Python venv does not hold: Debian's
# chromium (WebGL2 through SwiftShader) and the viewer's pinned npm packages.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v chromium >/dev/null 2>&1; then
  echo "[test-setup] installing Debian chromium" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
    || { echo "[test-setup] could not install chromium; browser tests will fail" >&2; }
fi
# Debian's ffmpeg: `takigi render --video` muxes the frames and the audio with it (docs/music.md)
if ! command -v ffmpeg >/dev/null 2>&1; then
  echo "[test-setup] installing Debian ffmpeg" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq ffmpeg >/dev/null) \
    || { echo "[test-setup] could not install ffmpeg; the video tests will be skipped" >&2; }
fi
bash scripts/viewer-build.sh
# Blender as a Python module for the Blender import tests (tests/export/test_blender.py):
# its own venv, since bpy pins numpy 1.26 (requirements-bpy.lock). A failed install leaves
# those two tests skipped, saying why; everything else runs.
if [ ! -f .venv-bpy/.installed ] || [ requirements-bpy.lock -nt .venv-bpy/.installed ]; then
  echo "[test-setup] installing bpy (Blender as a Python module) into .venv-bpy" >&2
  if ${PY:-python3.11} -m venv .venv-bpy && .venv-bpy/bin/pip install -q -r requirements-bpy.lock; then
    touch .venv-bpy/.installed
  else
    echo "[test-setup] could not install bpy; the Blender import tests will be skipped" >&2
  fi
fi
