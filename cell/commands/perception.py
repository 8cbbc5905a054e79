"""`cell perception synth|import|train|calibrate|eval`: synthetic and imported data, KeypointNet training and the
paper's metrics."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser("perception", help="keypoint perception: synthetic data, training, evaluation")
    sub = parser.add_subparsers(dest="perception_command", metavar="ACTION", required=True)

    synth = sub.add_parser("synth", help="render a labelled synthetic dataset (COCO keypoints)")
    synth.add_argument("--out", required=True, type=Path, help="dataset folder to write")
    synth.add_argument("--n", type=int, default=1500, help="number of frames (two shoes each)")
    synth.add_argument("--seed", type=int, default=1)
    synth.add_argument("--packing-pairs", type=int, metavar="N", default=None,
                       help="instead of random scenes, every frame the camera sees while N pairs are packed in the "
                            "simulator (shoes against the box, on its rim, the packed pair)")
    synth.set_defaults(func=_synth)

    train = sub.add_parser("train", help="train KeypointNet on a COCO keypoints folder")
    train.add_argument("--data", required=True, type=Path, nargs="+",
                       help="dataset folder(s) (annotations.json + images); several are pooled")
    train.add_argument("--out", type=Path, default=Path("runs/keypointnet.pt"), help="weights file to write")
    train.add_argument("--epochs", type=int, default=24)
    train.add_argument("--batch-size", type=int, default=16)
    train.add_argument("--lr", type=float, default=1e-3)
    train.add_argument("--lr-drop", type=float, default=0.85, help="fraction of epochs after which lr = 1e-4")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    train.add_argument("--limit", type=int, default=None, help="use only the first N shoes (quick runs)")
    train.add_argument("--input-size", type=int, default=None,
                       help="crop and heat-map side in pixels (default: perception.crop.CROP_SIZE)")
    train.add_argument("--init", type=Path, default=None,
                       help="weights file to fine-tune from (its architecture replaces --input-size)")
    train.add_argument("--resume", action="store_true", help="continue from OUT.ckpt")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.set_defaults(func=_train)

    imp = sub.add_parser("import", help="import a CVAT or Label Studio COCO keypoints export as a dataset folder")
    imp.add_argument("source", type=Path, help="the export: a .zip or its unpacked folder")
    imp.add_argument("--from", dest="tool", required=True, choices=("cvat", "label-studio"),
                     help="the labelling tool that wrote it (docs/perception.md, 'Real frames')")
    imp.add_argument("--out", required=True, type=Path, help="dataset folder to write (new)")
    imp.add_argument("--keypoints", default=None, metavar="NAMES",
                     help="CVAT: the tool's point names, ours=theirs,... (default: the same names); Label Studio: "
                          "our five names in the labels' model_index order (default: toe,heel,topline,outside,inside)")
    imp.add_argument("--category", default=None,
                     help="CVAT: the skeleton label of the shoes (default: the one named shoe, or the only one)")
    imp.set_defaults(func=_import)

    cal = sub.add_parser("calibrate", help="choose the visibility threshold on a held-out set, store it in WEIGHTS")
    cal.add_argument("--data", required=True, type=Path, nargs="+",
                     help="labelled COCO keypoints folder(s), pooled (not the test set)")
    cal.add_argument("--weights", required=True, type=Path)
    cal.set_defaults(func=_calibrate)

    ev = sub.add_parser("eval", help="the paper's metrics on a held-out set, beside the paper's numbers")
    src = ev.add_mutually_exclusive_group()
    src.add_argument("--data", type=Path, help="labelled COCO keypoints folder")
    src.add_argument("--synthetic", type=int, metavar="N", help="render N fresh frames (default 100)")
    ev.add_argument("--seed", type=int, default=7, help="seed of the synthetic frames")
    ev.add_argument("--weights", type=Path, default=None, help="weights file (default: the shipped weights)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.set_defaults(func=_eval)


def _synth(args: argparse.Namespace) -> int:
    from perception.synth import write_dataset

    if args.packing_pairs is not None:
        from cell.tools.packing_frames import write_packing_frames

        path, frames = write_packing_frames(args.out, args.packing_pairs, args.seed, progress=True)
        print(f"wrote {path} ({frames} frames of {args.packing_pairs} packed pairs)")
        return 0
    path = write_dataset(args.out, args.n, args.seed, progress=True)
    print(f"wrote {path}")
    return 0


def _train(args: argparse.Namespace) -> int:
    from perception.network import NetConfig
    from perception.train import TrainConfig, train

    net = NetConfig() if args.input_size is None else NetConfig(input_size=args.input_size)
    cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, lr_drop=args.lr_drop,
                      seed=args.seed, threads=args.threads, limit=args.limit, net=net)
    result = train(args.data, args.out, cfg, resume=args.resume, progress=not args.quiet, init=args.init)
    print(f"wrote {result['weights']} (checkpoint {result['checkpoint']})")
    return 0


def _import(args: argparse.Namespace) -> int:
    from perception.dataset import DatasetError
    from perception.importers import import_export

    names: dict[str, str] | list[str] | None = None
    if args.keypoints:
        parts = [p.strip() for p in args.keypoints.split(",") if p.strip()]
        names = dict(p.split("=", 1) for p in parts) if all("=" in p for p in parts) else parts
    try:
        summary = import_export(args.source, args.out, args.tool, names, args.category)
    except (OSError, DatasetError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {summary.annotations}: {summary.shoes} shoes in {summary.images} frames")
    for why in summary.skipped:
        print(f"skipped {why}", file=sys.stderr)
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from perception.evaluate import calibrate

    try:
        result = calibrate(args.data, args.weights)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


def _eval(args: argparse.Namespace) -> int:
    from perception.evaluate import evaluate_dataset, evaluate_synthetic, format_report

    try:
        if args.data is not None:
            report = evaluate_dataset(args.data, args.weights)
        else:
            report = evaluate_synthetic(args.synthetic or 100, args.seed, args.weights)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report) if args.json else format_report(report))
    return 0
