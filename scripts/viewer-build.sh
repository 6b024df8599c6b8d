#!/usr/bin/env bash
# Builds the browser viewer (viewer/dist) from its pinned npm packages (package-lock.json).
set -euo pipefail
cd "$(dirname "$0")/../viewer"
if [ ! -d node_modules ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  npm ci --no-audit --no-fund --loglevel=error
fi
npm run --silent build
