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
bash scripts/viewer-build.sh
