"""`pathguard review DIR`: a flight record's pictures drawn again and its account in words."""

from __future__ import annotations

import argparse

from pathguard.commands import common

HELP = "re-draw route.png and timeline.png of a flight record (sim --out folder or a run record) and summarise it"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("record", metavar="DIR", help="the record folder (summary.json, events.jsonl, timeline.jsonl)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write the pictures here instead of into the record (e.g. a record on read-only media)")
    common.add_json(p)


def main(args: argparse.Namespace) -> int:
    from pathguard.report.review import describe, draw_record

    review, pictures = draw_record(args.record, args.out)
    if args.json:
        s = review.summary
        common.print_json({"record": str(review.folder), "kind": review.kind, "name": review.name,
                           "completed": bool(s.get("completed")), "tps_visited": s.get("tps_visited", []),
                           "tps_planned": s.get("tps_planned"), "reroutes": s.get("reroutes", 0),
                           "replans": s.get("replans", 0), "collisions": s.get("collisions"),
                           "min_clearance_m": s.get("min_clearance_m"), "samples": len(review.samples),
                           "pictures": {k: str(v) for k, v in pictures.items()}, "problems": review.problems})
    else:
        common.say(describe(review))
        common.say(f"  wrote {', '.join(str(p) for p in pictures.values())}")
    return 0
