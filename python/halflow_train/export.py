"""Weights from a training checkpoint, e.g. of an unfinished run:
`python -m halflow_train.export RUN_DIR/checkpoint.npz -o halflow.safetensors`.
(A finished run exports by itself, after re-estimating BatchNorm statistics;
this takes the checkpoint's moving statistics as they are.)"""
import argparse
import sys

from .checkpoint import export_checkpoint


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m halflow_train.export", description=__doc__)
    ap.add_argument("checkpoint")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--preset", default="ft3d", help="preset recorded in the metadata")
    ap.add_argument("--note", default="unfinished training run", help="training-data note for the metadata")
    ap.add_argument("--raw", action="store_true",
                    help="the last step's parameters, not their moving average (runs with --ema keep one)")
    a = ap.parse_args(argv)
    try:
        export_checkpoint(a.checkpoint, a.output, a.preset, a.note, raw=a.raw)
    except (OSError, ValueError, KeyError) as e:
        sys.exit(f"error: {a.checkpoint}: {e}")
    print(f"wrote {a.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
