#!/usr/bin/env bash
# Runs every fuzz target (or the targets named in the second argument) for SECONDS each
# (default 600), one after another, with the seed inputs in seeds/. cargo-fuzz needs nightly
# features: RUSTC_BOOTSTRAP=1 enables them on the stable toolchain this project uses.
# Usage: fuzz/run.sh [SECONDS] ["TARGET ..."]
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-600}
targets=${2:-"csv oem_kvn oem_xml sp3 scenario capability eop score"}
for t in $targets; do
  mkdir -p corpus/$t
  echo "== $t for ${secs}s"
  RUSTC_BOOTSTRAP=1 cargo fuzz run -O "$t" "corpus/$t" "seeds/$t" -- -max_total_time="$secs" -rss_limit_mb=4096 2>&1 | tail -n 4
done
