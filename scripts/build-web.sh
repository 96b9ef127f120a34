#!/usr/bin/env bash
# Builds the browser application.
#   scripts/build-web.sh              wasm (cargo + wasm-bindgen [+ wasm-opt]) into www/pkg, then the site into dist/
#   scripts/build-web.sh --wasm       only the wasm step
#   scripts/build-web.sh --site       only the site step (needs www/pkg from an earlier wasm step)
#   scripts/build-web.sh --if-needed  skip the wasm step when www/pkg is newer than every Rust source
# Environment: WASM_OPT=0 skips wasm-opt (npm binaryen; never Debian's binaryen, whose output Chromium rejects).
#              CUBECORR_MOCK_PKG=1 bundles tests/e2e/mock-pkg instead of the wasm (UI development only).
set -euo pipefail
cd "$(dirname "$0")/.."

log() { printf '[build-web] %s\n' "$*" >&2; }

do_wasm=1 do_site=1 if_needed=0
for a in "$@"; do
  case "$a" in
    --wasm) do_site=0 ;;
    --site) do_wasm=0 ;;
    --if-needed) if_needed=1 ;;
    *) echo "unknown argument: $a" >&2; exit 2 ;;
  esac
done
[ "${CUBECORR_MOCK_PKG:-0}" = 1 ] && do_wasm=0

pkg=www/pkg/cubecorr_bg.wasm
if [ "$do_wasm" = 1 ] && [ "$if_needed" = 1 ] && [ -f "$pkg" ] && [ -f www/pkg/cubecorr.js ]; then
  newer=$(find src Cargo.toml Cargo.lock -newer "$pkg" -print -quit 2>/dev/null || true)
  if [ -z "$newer" ]; then log "www/pkg is up to date"; do_wasm=0; else log "rebuilding wasm ($newer changed)"; fi
fi

if [ "$do_wasm" = 1 ]; then
  command -v wasm-bindgen >/dev/null || { echo "wasm-bindgen not found: run scripts/setup.sh" >&2; exit 1; }
  log "cargo build --release --lib --target wasm32-unknown-unknown"
  cargo build --release --lib --target wasm32-unknown-unknown
  target_dir=$(cargo metadata --format-version 1 --no-deps | node -e 'let s="";process.stdin.on("data",d=>s+=d).on("end",()=>console.log(JSON.parse(s).target_directory))')
  rm -rf www/pkg.tmp
  wasm-bindgen --target web --out-dir www/pkg.tmp "$target_dir/wasm32-unknown-unknown/release/cubecorr.wasm"
  if [ "${WASM_OPT:-1}" != 0 ] && [ -x node_modules/.bin/wasm-opt ]; then
    log "wasm-opt -O3 (npm binaryen)"
    node_modules/.bin/wasm-opt -O3 --enable-bulk-memory --enable-nontrapping-float-to-int --enable-reference-types \
      --enable-multivalue --enable-sign-ext --enable-mutable-globals \
      www/pkg.tmp/cubecorr_bg.wasm -o www/pkg.tmp/cubecorr_bg.opt.wasm
    mv www/pkg.tmp/cubecorr_bg.opt.wasm www/pkg.tmp/cubecorr_bg.wasm
  fi
  rm -rf www/pkg && mv www/pkg.tmp www/pkg
  raw=$(stat -c %s "$pkg"); gz=$(gzip -9 -c "$pkg" | wc -c)
  log "www/pkg/cubecorr_bg.wasm: $raw bytes raw, $gz bytes gzip -9"
fi

if [ "$do_site" = 1 ]; then
  [ -x node_modules/.bin/esbuild ] || { echo "node_modules missing: run npm ci (or scripts/setup.sh)" >&2; exit 1; }
  node scripts/bundle-web.mjs
fi
