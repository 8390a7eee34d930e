#!/usr/bin/env bash
# navcal against the numpy/scipy peer (docs/bench/peer.py) in one run: builds navcal,
# installs the peer's pinned requirements, and runs `navcal bench --peer`, which generates
# the seeded data set, times `navcal calibrate` and the peer on the same CSV, and prints
# every table of docs/benchmarks.md plus the ratios. Extra arguments go to `navcal bench`
# (e.g. --e2e-rows 100000, --max-rows 10000000).
set -euo pipefail
cd "$(dirname "$0")/../.."
python3 -m pip install --quiet -r docs/bench/requirements.txt
cargo build --release -p navcal
exec target/release/navcal bench --peer docs/bench/peer.py "$@"
