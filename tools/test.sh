#!/usr/bin/env bash
# fieldpilot's whole test suite: the README's test command and what CI runs (.ci/run).
# Needs the Rust toolchain (cargo, clippy, rustfmt) and python3 with venv + pip; it makes
# its own virtual environment (target/venv) with pymavlink, pytest, gymnasium, maturin and
# stable-baselines3 from PyPI, and builds the Python package's wheel into it.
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
# The core modules must not reach for I/O, time or global RNGs (DESIGN.md §1); only the
# CLI (src/main.rs, src/cli/) and the socket shells (src/link/) may.
if grep -rnE 'std::net|tokio|std::time|SystemTime|Instant::|thread_rng|OnceLock|lazy_static|static mut' \
    src --include='*.rs' | grep -v -e '^src/main.rs' -e '^src/cli/' -e '^src/link/'; then
  echo "the pure core uses I/O, clocks or globals (see above)" >&2
  exit 1
fi
step "layers: no import from a lower layer up, no loop, no file much over 800 lines"
python3 tools/check_layers.py
step "rust tests"
cargo test --release --locked
step "dialect"
python3 tools/check_dialect.py dialects/fieldpilot.xml
step "python environment (target/venv: pymavlink, pytest, MAVSDK, MAVProxy, gymnasium, maturin, stable-baselines3)"
VENV=target/venv
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/pip" install --quiet --disable-pip-version-check -r tools/requirements.txt
"$VENV/bin/pip" install --quiet --disable-pip-version-check --no-deps -r tools/requirements-nodeps.txt
"$VENV/bin/pip" install --quiet --disable-pip-version-check -r python/requirements-test.txt
step "python tools, mission tests and real clients (pymavlink, MAVSDK, MAVProxy against fieldpilot sim over UDP)"
cargo build --release --locked --quiet
(cd tools && "../$VENV/bin/python" -m pytest -q -p no:cacheprovider .)
step "python package (python/: the wheel built with maturin, Gymnasium's checker, rollouts against the CLI, SB3)"
cargo clippy --release --locked -p fieldpilot-python -- -D warnings
rm -rf target/wheels
"$VENV/bin/maturin" build --quiet --release --locked -m python/Cargo.toml --out target/wheels
"$VENV/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps target/wheels/fieldpilot-*.whl
# From the top: `python -m pytest` puts the working directory first on sys.path, and in
# python/ that would import the source tree (without its compiled core) over the wheel.
"$VENV/bin/python" -m pytest -q -p no:cacheprovider python/tests
step "main job (README)"
cargo run --release --locked --quiet -- fly --out target/fly-out
echo
echo "all tests passed"
