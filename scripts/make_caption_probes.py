"""Build the caption probes shipped in the package (``src/frame_retrieval/data/caption-probes``; issue 12, point 2).

    frame world build --size small --seed 0 --out runs/p2/world-small
    frame protocol build --world runs/p2/world-small --out runs/p2/world-small-protocol
    python scripts/make_caption_probes.py --protocol runs/p2/world-small-protocol [--hidden 256,128] [--epochs 80]
    python scripts/make_caption_probes.py --from runs/p2/probes/world-small-t        # or: convert trained probes

Trains FRAME-T probes (input ``t``: the bundled MiniLM caption embedding) on the protocol's training pool, or takes
a trained probe folder, and writes them as float16 (``ProbeSet.save(half=True)``) with the validation report, the
size in bytes and where they came from in the manifest's ``extra``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "src" / "frame_retrieval" / "data" / "caption-probes"


def main(argv: list[str] | None = None) -> int:
    from frame_retrieval.probes import ProbeConfig, ProbeSet
    from frame_retrieval.probes.model import REPORT_FILE, WEIGHTS_FILE, write_json_atomic

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--protocol", help="a world protocol folder to train on")
    src.add_argument("--from", dest="from_dir", help="an already trained 't' probe folder")
    ap.add_argument("--hidden", default="256,128", help="hidden sizes when training (default: the paper's)")
    ap.add_argument("--epochs", type=int, default=80)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trained-on", default="the embedded world's captions (small world, seed 0)")
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    args = ap.parse_args(argv)
    report = None
    if args.protocol:
        from frame_retrieval.probes.pipeline import train_from_protocol

        h1, h2 = (int(x) for x in args.hidden.split(","))
        tmp = Path(args.out).with_name(".caption-probes-train")
        probes, report = train_from_protocol(args.protocol, "t", tmp, ProbeConfig(hidden=(h1, h2), epochs=args.epochs,
                                                                                   seed=args.seed), progress=True)
    else:
        probes = ProbeSet.load(args.from_dir)
        report = ProbeSet.load_report(args.from_dir)
    if probes.input_kind != "t":
        raise SystemExit(f"expected 't' probes (caption embeddings); got {probes.input_kind!r}")
    # no local paths in a file that ships: keep the folder names only
    local = {k: Path(str(v)).name for k, v in probes.extra.items() if k in ("protocol", "memory_root")}
    probes.extra = {**probes.extra, **local, "trained_on": args.trained_on}
    out = probes.save(args.out, half=True)
    if report is not None:
        write_json_atomic(out / REPORT_FILE, report)
    size = (out / WEIGHTS_FILE).stat().st_size
    print(json.dumps({"out": str(out), "attributes": ProbeSet.load(out).n_attributes, "weights_bytes": size,
                      "hash": ProbeSet.load(out).hash}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
