#!/usr/bin/env bash
# Seeds fuzz/corpus/ from the shared captures and the sample manifest: each BVH family's
# hierarchy with its first frames only (a few KB each, so nothing large is committed), one of
# them gzip-compressed, and config/mocap-sample.toml. The session seeds are written by the
# session target itself from the real clips (RECOIL_FUZZ_SEEDS, see fuzz_targets/session.rs).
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
ls -l corpus/*
