# Sourced by train-cpu.sh and train-gpu.sh with H (the halflow binary) and SIM
# (a folder) set: simulates the matching recipe's data when missing (deterministic
# from the seeds; never committed) and sets DATA and VAL, the trainer's
# --data / --val arguments, WEIGHTS, its --data-weights, and MOTION, the extra
# PC2 motion and frame gaps (STILL: share of pairs without the extra motion,
# default 0.15; GAP_P: sim-seq gap probabilities, default the trainer's;
# MEAN_WEIGHT: the loss's extra weight on each pair's mean error, default 0;
# FIT_WEIGHT: the same on the affine part of its error (its rigid motion), default 1
# since 2026-12-23's run 9 (the runs that made steps 24,631, 26,406, 32,670, 37,419 and 48,836);
# MIRROR_P: share of pairs mirrored left to right, default 0.5 since the same
# run (the candidate had learned a turn on straight streets);
# LOSS: the per-point loss, default norm: the paper's |error|, which trained
# faster than the released code's squared error in 2026-12-23's run 7);
# VAL_PAIRS: pairs per validation source, default 48 since run r11
# (16 pairs of one street rose while the engine's 100 held-out pairs improved).
STREETS=(11 12 13 14 15 16 17 18 19 20 21 22)
for s in "${STREETS[@]}"; do
  [ -d "$SIM/street-$s" ] || "$H" simulate "$SIM/street-$s" --frames 300 --seed "$s" -q
done
[ -d "$SIM/flying-21" ] || "$H" simulate "$SIM/flying-21" --mode flying --frames 1500 --seed 21 -q
[ -d "$SIM/street-900" ] || "$H" simulate "$SIM/street-900" --frames 60 --seed 900 -q
[ -d "$SIM/flying-900" ] || "$H" simulate "$SIM/flying-900" --mode flying --frames 60 --seed 900 -q
DATA=()
for s in "${STREETS[@]}"; do DATA+=(--data "sim-seq:$SIM/street-$s"); done
DATA+=(--data "sim-flying:$SIM/flying-21")
VAL=(--val "sim-seq:$SIM/street-900" --val "sim-street:$SIM/street-900" --val "sim-flying:$SIM/flying-900")
VAL+=(--val-pairs "${VAL_PAIRS:-48}")
# Streets share 0.9 of the draws equally, flying objects 0.1.
STREET_P=$(awk -v n="${#STREETS[@]}" 'BEGIN { printf "%.6g", 0.9 / n }')
WEIGHTS=$(printf "$STREET_P,%.0s" "${STREETS[@]}")0.1
MOTION=(--ego-yaw 3 --ego-shift 0.4,0.08,0.8 --still-p "${STILL:-0.15}" --mirror-p "${MIRROR_P:-0.5}")
[ -z "${GAP_P:-}" ] || MOTION+=(--gap-p "$GAP_P")
[ -z "${MEAN_WEIGHT:-}" ] || MOTION+=(--mean-weight "$MEAN_WEIGHT")
MOTION+=(--fit-weight "${FIT_WEIGHT:-1}")
MOTION+=(--loss "${LOSS:-norm}")
