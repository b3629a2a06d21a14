"""``cubecorr export MODEL_DIR``: ONNX (checked against PyTorch with ONNX Runtime) and the
quantised flight blob read from the ONNX initialisers (ground/export.py, docs/learning.md)."""

from __future__ import annotations

import argparse

from flight.errors import InputError
from ground.export import export_model, requantize_model


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="ONNX + quantised flight blob of a trained model",
                       description=__doc__)
    p.add_argument("model_dir", help="a model directory written by cubecorr train (OUT/<arch>)")
    p.add_argument("--requantize", action="store_true",
                   help="re-make flight.blob from the directory's model.onnx alone (no "
                   "checkpoint; keeps model.onnx and the ONNX checks of the last export)")
    p.add_argument("--weight-bits", type=int, choices=(8, 16), default=8,
                   help="W, R and head weights as int8 (8, the default) or int16 (16: blob "
                   "dtype 2, twice the weight memory)")
    p.add_argument("--input-weight-bits", type=int, choices=(8, 16), default=None,
                   help="layer 0's W alone as int16 (16) in an int8 blob: the matrix that "
                   "holds most of the int8 error, 4 %% of the weights (default: as "
                   "--weight-bits)")
    p.add_argument("--drop-outputs", default="",
                   help="comma-separated outputs the exported network holds at exactly zero "
                        "(dv_r_mps, dv_t_mps, dv_n_mps, shift_s), e.g. shift_s: the residual "
                        "without its learned timing (docs/learning.md, session 10); full "
                        "export only")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> dict:
    drop = tuple(n for n in args.drop_outputs.split(",") if n)
    if args.requantize:
        if drop:
            raise InputError("--drop-outputs needs a full export (the network changes); "
                             "--requantize keeps model.onnx as it is")
        out = requantize_model(args.model_dir, weight_bits=args.weight_bits,
                               input_weight_bits=args.input_weight_bits)
    else:
        out = export_model(args.model_dir, weight_bits=args.weight_bits,
                           input_weight_bits=args.input_weight_bits, drop_outputs=drop)
    return {"model_dir": str(args.model_dir), **out}


def render(out: dict) -> str:
    q = out["quantisation"]["max_error_over_range"]
    worst = max(q.values())
    return (f"{out['model_dir']}: {out['onnx_file']} (ORT vs PyTorch "
            f"{out['onnx_vs_torch_max_abs']:.1e}), {out['blob_file']} "
            f"{out['blob_bytes']} bytes, fixed vs float max {100 * worst:.2f} % of range "
            f"(calibrated on {out['quantisation']['calibrated_on']})")
