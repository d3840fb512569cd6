#!/usr/bin/env bash
# fieldpilot's whole test suite: the README's test command and what CI runs (.ci/run).
# Needs only the Rust toolchain (cargo, clippy, rustfmt) and python3 (standard library).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }

step "format"
cargo fmt --check
step "lint (warnings are errors)"
cargo clippy --release --all-targets --locked -- -D warnings
step "docs (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --locked --quiet
step "core: no sockets, clocks or globals in the pure modules"
# The core modules must not reach for I/O, time or global RNGs (DESIGN.md §1).
if grep -rnE 'std::net|tokio|std::time|SystemTime|Instant::|thread_rng|OnceLock|lazy_static|static mut' \
    src --include='*.rs' | grep -v '^src/main.rs'; then
  echo "the pure core uses I/O, clocks or globals (see above)" >&2
  exit 1
fi
step "rust tests"
cargo test --release --locked
step "dialect"
python3 tools/check_dialect.py dialects/fieldpilot.xml
step "python tools"
python3 -m unittest discover -s tools -p 'test_*.py'
step "main job (README)"
cargo run --release --locked --quiet -- run
echo
echo "all tests passed"
