#!/usr/bin/env bash
# Seeds fuzz/corpus/ from the shared captures and the sample manifest: each BVH family's
# hierarchy with its first frames only (a few KB each), one of them gzip-compressed, and
# config/mocap-sample.toml; then the session seeds, which the session target writes itself from
# the real clips (RECOIL_FUZZ_SEEDS, see fuzz_targets/session.rs). The corpus is not committed
# (the captures stay out of the repository): run this first. Needs cargo-fuzz and nightly.
set -euo pipefail
cd "$(dirname "$0")"
mocap="${RECOIL_MOCAP_DIR:-../../shared/mocap}"
mkdir -p corpus/bvh corpus/manifest corpus/session
frames=6
for f in cmu/walk/02_01.bvh lafan1/segments/pushAndStumble1_subject3_backward.bvh \
         animdrawings/walk/walking.bvh cmu-biovision/jump/jumping_jacks.bvh; do
  out="corpus/bvh/$(basename "$f" .bvh)-head.bvh"
  # The hierarchy, "Frames: N" rewritten, the frame time, then N frame lines (CRLF kept).
  awk -v n="$frames" '
    /^[ \t]*Frames:/ { sub(/[0-9]+/, n); print; next }
    /^[ \t]*Frame Time:/ { print; body = 1; next }
    body { if (k++ < n) print; next }
    { print }' "$mocap/$f" > "$out"
done
gzip -9 -c corpus/bvh/02_01-head.bvh > corpus/bvh/02_01-head.bvh.gz
cp ../config/mocap-sample.toml corpus/manifest/mocap-sample.toml
# The first entries alone: a small manifest that still holds every table kind.
head -c 2000 ../config/mocap-sample.toml > corpus/manifest/mocap-sample-head.toml
RECOIL_MOCAP_DIR="$mocap" RECOIL_FUZZ_SEEDS=corpus/session \
  cargo +nightly fuzz run session -s none -- -runs=1 >/dev/null 2>&1
ls -l corpus/*
