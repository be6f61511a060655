#!/usr/bin/env bash
# Every number of weights/README.md (the model card), measured with the engine:
#   bash scripts/model-card.sh [WEIGHTS] [OUT]
# WEIGHTS defaults to the built-in weights, OUT to card/. Held-out simulator
# data (seeds 901, 902, 903: never used in training) is generated under
# $SIM (default sim-heldout/) when missing. Takes about 80 minutes on 2 CPU
# cores (lavapipe), most of it the odometry over 1,400 frames (1.1 km: the
# odometry target asks for at least 1 km) and the ICP baselines on the same frames;
# BASELINES=0 skips the baselines (they do not depend on the weights: about
# 11 minutes without them on this 2-core machine).
set -euo pipefail
cd "$(dirname "$0")/.."
WEIGHTS="${1:-}"
OUT="${2:-card}"
SIM="${SIM:-sim-heldout}"
BASELINES="${BASELINES:-1}"
mkdir -p "$OUT"
cargo build --release -q
python3 -c 'import scipy' 2>/dev/null || python3 -m pip install -q scipy  # the KITTI checks' ICP
H=./target/release/halflow
W=()
[ -n "$WEIGHTS" ] && W=(--weights "$WEIGHTS")
B=()
[ "$BASELINES" = 0 ] || B=(--baselines)

[ -d "$SIM/street-901" ] || $H simulate "$SIM/street-901" --frames 101 --seed 901 -q
[ -d "$SIM/flying-902" ] || $H simulate "$SIM/flying-902" --mode flying --frames 100 --seed 902 -q
# The odometry sequence: 1,400 frames, 1,109 m (a folder of its own: the 1,101-frame one was 860 m).
SEQ="$SIM/street-903-1400"
[ -d "$SEQ" ] || $H simulate "$SEQ" --frames 1400 --seed 903 -q

echo "== scene flow, held-out simulated LiDAR pairs (seed 901), KITTI protocol"
$H eval "$SIM/street-901" "${W[@]}" --protocol kitti "${B[@]}" --json "$OUT/eval-street-901.json" | tee "$OUT/eval-street-901.txt"
echo "== scene flow, held-out flying-objects pairs (seed 902), FT3D protocol"
$H eval "$SIM/flying-902" "${W[@]}" --protocol ft3d "${B[@]}" --json "$OUT/eval-flying-902.json" | tee "$OUT/eval-flying-902.txt"
echo "== real KITTI frames: static points vs the ground-truth ego-motion"
$H eval data/kitti-00 "${W[@]}" "${B[@]}" --per-pair --json "$OUT/eval-kitti-00.json" | tee "$OUT/eval-kitti-00.txt"
echo "== real KITTI frames: same scan twice, reversed pair, every kept point (3 seeds)"
python3 python/scripts/kitti_flow_checks.py data/kitti-00 --halflow "$H" "${W[@]}" \
    --json "$OUT/kitti-flow-checks.json" | tee "$OUT/kitti-flow-checks.txt"
echo "== real KITTI frames: odometry over the 4 frames"
$H odometry data/kitti-00 "${W[@]}" --solver plain,cauchy --calib data/kitti-00/calib.txt --gt data/kitti-00/poses.txt \
    -o "$OUT/kitti-00.txt" | tee "$OUT/odometry-kitti-00.txt"
echo "== odometry, held-out simulated sequence (seed 903, 1,400 frames)"
$H odometry "$SEQ/velodyne" "${W[@]}" --solver plain,cauchy --gt "$SEQ/poses.txt" \
    -o "$OUT/street-903.txt" --resume | tee "$OUT/odometry-street-903.txt"
# street-903.txt is the plain solver's, street-903-cauchy.txt the robust one's.
$H score-poses "$OUT/street-903.txt" --gt "$SEQ/poses.txt" --json "$OUT/score-903-plain.json"
$H score-poses "$OUT/street-903-cauchy.txt" --gt "$SEQ/poses.txt" --json "$OUT/score-903-cauchy.json"
for est in street-903 street-903-cauchy; do
    python3 python/scripts/motion_kept.py "$OUT/$est.txt" "$SEQ/poses.txt" --json "$OUT/kept-$est.json"
done | tee "$OUT/motion-kept-903.txt"
[ "$BASELINES" = 0 ] && exit 0
echo "== baselines on the same sequence: point-to-point ICP, point-to-plane ICP, KISS-ICP"
python3 -m pip install -q scipy kiss-icp
python3 python/scripts/baseline_odometry.py "$SEQ/velodyne" --out-dir "$OUT/baselines" \
    --gt "$SEQ/poses.txt" --halflow "$H" | tee "$OUT/baselines.txt"
