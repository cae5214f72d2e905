#!/usr/bin/env bash
# The Python suite: build the package into a fresh venv and run pytest.
# Run from anywhere after `cargo test --release` (which built the CLI the
# bit-for-bit tests compare with); reuses CARGO_TARGET_DIR when set.
set -euo pipefail
cd "$(dirname "$0")/.."
started=$(date +%s)

target="${CARGO_TARGET_DIR:-$PWD/target}"
export CARGO_TARGET_DIR="$target"
# The CLI the tests compare with (`cargo test` builds it).
cargo build --release --bin srcbot

# A venv of its own (a system Python may be externally managed, PEP 668).
venv="${SRCBOT_PY_VENV:-$target/python-venv}"
if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' 2>/dev/null; then
  if command -v apt-get >/dev/null 2>&1; then
    apt-get install -y --no-install-recommends python3 python3-venv python3-pip
  fi
fi
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import sys' 2>/dev/null; then
  rm -rf "$venv"
  python3 -m venv "$venv"
fi
py="$venv/bin/python"
# The build backend runs the venv's `maturin` by name.
export PATH="$venv/bin:$PATH"
# A copy of the CLI for this suite alone: another build into a shared
# target dir cannot swap it underneath the comparisons.
cp "$target/release/srcbot" "$venv/srcbot-cli"
export SRCBOT_BIN="$venv/srcbot-cli"
installs=$(date +%s)
"$py" -m pip install --upgrade --quiet pip
"$py" -m pip install --quiet maturin numpy pytest pandas ray matplotlib
echo "python test requirements installed in $(( $(date +%s) - installs )) s"

# Build and install the package (the extension links srcbot without its
# default features; the shared target dir keeps the dependencies' builds).
built=$(date +%s)
"$py" -m pip install --quiet --no-build-isolation --force-reinstall --no-deps ./python
echo "python package built and installed in $(( $(date +%s) - built )) s"

# pytest exits 5 when it collects no test: that is a failure here too.
# From the repository root, so that `import srcbot` finds the installed
# package, not the source folder python/srcbot (which has no extension).
set +e
"$py" -m pytest -p no:cacheprovider -ra python/tests
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests in python/tests: failing" >&2
  exit 1
fi
echo "python build and suite: $(( $(date +%s) - started )) s"
exit "$rc"
