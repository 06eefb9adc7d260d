#!/usr/bin/env bash
# Rebuild dist/viewer.js (three.js and src/main.js bundled by esbuild) from the versions pinned
# in package-lock.json. `--check` rebuilds into a temporary file and fails when the committed
# bundle differs (CI runs it).
set -euo pipefail
cd "$(dirname "$0")"
command -v npm >/dev/null || { echo "viewer/build.sh: npm (Node.js) is required"; exit 1; }
npm ci --no-audit --no-fund --loglevel=error
if [ "${1:-}" = "--check" ]; then
  tmp=$(mktemp -d)
  npx esbuild src/main.js --bundle --minify --format=iife --target=es2020 --legal-comments=none \
    --log-level=warning --outfile="$tmp/viewer.js"
  cmp -s "$tmp/viewer.js" dist/viewer.js || { echo "viewer/dist/viewer.js is stale: run viewer/build.sh"; exit 1; }
  echo "viewer/dist/viewer.js is up to date"
else
  npm run --silent build
  cp node_modules/three/LICENSE dist/LICENSE-three.txt
fi
