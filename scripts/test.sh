#!/usr/bin/env bash
# Runs every test of the project: native cargo tests, wasm-bindgen-test in headless Chromium, and the browser
# end-to-end tests. Installs missing tools first (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
# every section's heading gives the seconds since the start, so a slow CI run shows where its time went
section() { echo "== $1 (at ${SECONDS} s) =="; }
section "set-up (scripts/setup.sh)"
bash scripts/setup.sh

export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"; chmod 700 "$XDG_RUNTIME_DIR"

section "native tests (cargo test)"
cargo test --no-fail-fast

section "documentation (cargo doc, warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --lib

section "wasm tests (wasm-bindgen-test, headless Chromium)"
export CHROMEDRIVER=/usr/bin/chromedriver
cargo test --target wasm32-unknown-unknown --test web
WASM_BINDGEN_TEST_TIMEOUT=600 cargo test --target wasm32-unknown-unknown --test web_gpu

if [ -d tests/e2e ] && [ -f package.json ] && grep -q '"test:e2e"' package.json; then
  section "browser end-to-end tests"
  npm run --silent test:e2e
fi

echo "== all tests passed in ${SECONDS} s =="
