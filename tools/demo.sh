#!/usr/bin/env bash
# `make demo`: run the toolkit's main job on the sample clip that the repository ships.
set -euo pipefail
out=${1:-out/demo}
rs=".venv/bin/robostriker"
mkdir -p "$out"
echo "== robostriker inspect data/samples/boxing_sample.bvh"
$rs inspect data/samples/boxing_sample.bvh
echo
echo "== robostriker inspect data/samples/boxing_sample.mvnx --json"
$rs inspect data/samples/boxing_sample.mvnx --json
echo
echo "== robostriker robot info g1"
$rs robot info g1
echo
echo "== robostriker retarget data/samples/boxing_sample.bvh --mirror"
$rs retarget data/samples/boxing_sample.bvh -o "$out/retarget" --mirror
echo
echo "== robostriker robot export g1 (MJCF and URDF)"
$rs robot export g1 --format mjcf -o "$out/robot"
$rs robot export g1 --format urdf -o "$out/robot"
echo
echo "demo outputs are in $out/"
