#!/usr/bin/env bash
# Issue 3's LMM bars in instructions instead of seconds: callgrind counts
# are repeatable on a shared, noisy machine where CPU time moves by 10-20 %
# between identical runs (not part of CI; needs valgrind).
#
# Usage: bench/lmm_instructions.sh [SCENE] [SIZE] [CC] [KI...]
#   defaults: scenes/generated/childpark_2l.toml 1024 100 1.1 2 3
#
# Counts the instructions of the render stage (`Integrator::render_tile`
# and the binning, `TileBins::build` and `LightBins::build`, inclusive:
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
    callgrind_annotate --inclusive=yes --threshold=100 "$out/$name.cg" 2>/dev/null |
        # render_tile's total is its line with the binary's name; the
        # binning's (inlined from another crate) is its own file's line,
        # plus the per-triangle functions both binnings run on the pool.
        awk '/render.rs:shading::render::Integrator::render_tile \[/ ||
             /tile_bins.rs:accel_grid::tile_bins::TileBins::build$/ ||
             /light_bins.rs:accel_grid::light_bins::LightBins::build \[/ ||
             /tile_bins.rs:accel_grid::tile_bins::View::footprint \[/ ||
             /tile_bins.rs:accel_grid::tile_bins::distance_bound \[/ ||
             /light_bins.rs:accel_grid::light_bins::may_touch_face \[/ {
                 gsub(",", "", $1); sum += $1 }
             END { printf "%.0f\n", sum }' >"$out/$name.ir"
}
export -f run
export bin scene size out
printf '%s\n' "${configs[@]}" | xargs -d '\n' -P 2 -I{} bash -c 'run "$@"' _ {}

ir() { cat "$out/$1.ir"; }
rt=$(ir rt)
base=$(ir noshadow)
echo "Instructions of the render stage, $scene at ${size}x${size}, CC $cc, one thread"
echo "(bench/lmm_instructions.sh; RT $rt, RT without shadows $base,"
echo " RT with camera rays through the accelerator $(ir rtaccel),"
echo " RT with shadow rays through the accelerator $(ir rtnolight))"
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
