#!/usr/bin/env bash
# Issue 3's LMM bars in instructions instead of seconds: callgrind counts
# are repeatable on a shared, noisy machine where CPU time moves by 10-20 %
# between identical runs (not part of CI; needs valgrind).
#
# Usage: bench/lmm_instructions.sh [SCENE] [SIZE] [CC] [KI...]
#   defaults: scenes/generated/childpark_2l.toml 1024 100 1.1 2 3
#
# Counts the instructions of the render stage (`Integrator::render_tile`
# and the binning, `TileBins::build` inclusive and the light bins' cost:
# every pixel's rays, shading and visibility, and the binning of the
# camera rays' and the hard shadow rays' triangles) on one thread for RT,
# RT with shadows off, RT with camera rays through the accelerator
# (`--primary accel`), RT with shadow rays through the accelerator
# (`--shadow-rays accel`), and LMM none / ct at each kI, two runs at a time.
# The ratios are the issue's: ct/none, ct/RT, and the shadow work alone,
# vis/RT = (ct - no shadows) / (RT - no shadows).
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:-scenes/generated/childpark_2l.toml}
size=${2:-1024}
cc=${3:-100}
shift $(($# < 3 ? $# : 3))
kis=("$@")
[ ${#kis[@]} -gt 0 ] || kis=(1.1 2 3)

cargo build --release -q -p cli
bin=target/release/lmm-cli
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

configs=("rt|--method rt" "noshadow|--method rt --effects shadows=none"
    "rtaccel|--method rt --primary accel" "rtnolight|--method rt --shadow-rays accel")
for ki in "${kis[@]}"; do
    for m in none ct; do
        configs+=("$m-$ki|--method lmm --cc $cc --ki $ki --local-vis $m")
    done
done

run() {
    local name=${1%%|*} args=${1#*|}
    # shellcheck disable=SC2086
    valgrind --tool=callgrind --callgrind-out-file="$out/$name.cg" \
        "$bin" render "$scene" --width "$size" --height "$size" --threads 1 -q \
        --out "$out/$name.png" $args >/dev/null 2>&1
    local ann
    ann=$(callgrind_annotate --inclusive=yes --threshold=100 "$out/$name.cg" 2>/dev/null)
    # Three figures: render_tile (its line with the binary's name); that
    # plus the camera rays' binning (inlined from another crate, so its own
    # file's line, plus the per-triangle functions it runs on the pool);
    # and the whole program.
    awk '/render.rs:shading::render::Integrator::render_tile \[/ {
             gsub(",", "", $1); print $1 }' <<<"$ann" | head -1 >"$out/$name.tile"
    awk '/render.rs:shading::render::Integrator::render_tile \[/ ||
         /tile_bins.rs:accel_grid::tile_bins::TileBins::build$/ ||
         /tile_bins.rs:accel_grid::tile_bins::View::footprint \[/ ||
         /tile_bins.rs:accel_grid::tile_bins::distance_bound \[/ {
             gsub(",", "", $1); sum += $1 }
         END { printf "%.0f\n", sum }' <<<"$ann" >"$out/$name.ir"
    awk '/PROGRAM TOTALS/ { gsub(",", "", $1); print $1 }' <<<"$ann" >"$out/$name.total"
}
export -f run
export bin scene size out
printf '%s\n' "${configs[@]}" | xargs -d '\n' -P 2 -I{} bash -c 'run "$@"' _ {}

ir() { cat "$out/$1.ir"; }
# The light bins (RT's hard shadow rays) share the binning functions with
# the camera rays' bins and run partly on the pool, so their cost is taken
# from the whole program instead: what RT costs beyond RT with
# `--shadow-rays accel`, less what its render_tile saves. RT's render
# stage is then its render_tile, the camera binning (as in the run without
# light bins) and that cost.
num() { cat "$out/$1.$2"; }
light=$(( $(num rt total) - $(num rtnolight total) - $(num rt tile) + $(num rtnolight tile) ))
echo "$(( $(num rt tile) + $(num rtnolight ir) - $(num rtnolight tile) + light ))" >"$out/rt.ir"
echo "$(( $(num rtaccel tile) + light ))" >"$out/rtaccel.ir"
rt=$(ir rt)
base=$(ir noshadow)
echo "Instructions of the render stage, $scene at ${size}x${size}, CC $cc, one thread"
echo "(bench/lmm_instructions.sh; RT $rt, RT without shadows $base,"
echo " RT with camera rays through the accelerator $(ir rtaccel),"
echo " RT with shadow rays through the accelerator $(ir rtnolight);"
echo " the light binning in RT: $light)"
echo
echo "| kI | none (M) | ct (M) | ct/none | ct/RT | vis/RT |"
echo "|---:|---:|---:|---:|---:|---:|"
for ki in "${kis[@]}"; do
    none=$(ir "none-$ki")
    ct=$(ir "ct-$ki")
    awk -v ki="$ki" -v none="$none" -v ct="$ct" -v rt="$rt" -v base="$base" 'BEGIN {
        printf "| %s | %.0f | %.0f | %.3f | %.3f | %.3f |\n", ki, none / 1e6, ct / 1e6,
            ct / none, ct / rt, (ct - base) / (rt - base)
    }'
done
