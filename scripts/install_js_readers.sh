#!/usr/bin/env bash
# Install Foxglove's own bag readers (@mcap/core, @foxglove/rosmsg, @foxglove/rosmsg2-serialization,
# versions pinned in test/js/package-lock.json) into test/js/node_modules, for the test that decodes a
# recorded bag as Foxglove does (test/test_robot_model.py). Without node and npm this does nothing and
# that test is skipped, saying why. Quick when already installed.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../test/js"
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
    echo "install_js_readers: node or npm not found; the Foxglove reader test will be skipped"
    exit 0
fi
stamp=node_modules/.stamp-package-lock
want=$(sha256sum package-lock.json | cut -d' ' -f1)
if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
    exit 0
fi
echo "install_js_readers: npm ci in test/js"
npm ci --no-audit --no-fund --loglevel=error
echo "$want" > "$stamp"
