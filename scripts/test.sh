#!/usr/bin/env bash
# The whole test suite: the Rust workspace, then the Python package, installed by pip into a
# virtual environment under target/ and tested with pytest (offline once installed).
set -euo pipefail
cd "$(dirname "$0")/.."

cargo test --workspace

venv=target/python-test-venv
python3 -m venv "$venv"
# The package is built with cargo's dev profile, which shares the dependencies `cargo test` just
# compiled; `pip install ./crates/manifam-py` without it builds the release profile users get.
# pip runs as the venv's python module: a venv's own pip script names the absolute path the venv
# was made at, so in a moved or copied target/ it would install into the old venv.
MATURIN_PEP517_ARGS="--profile dev" "$venv/bin/python" -m pip install --quiet ./crates/manifam-py pytest numpy "dask[distributed]"
"$venv/bin/python" -m pytest -q crates/manifam-py/tests
