"""``linefollow perceive``: the line state of camera images (PNG/JPEG), as the robot sees it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from linefollow.common.errors import LinefollowError


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text)
    p.add_argument("files", nargs="+", type=Path, metavar="FILE")
    p.add_argument("--json", action="store_true", help="one JSON list of results")
    p.set_defaults(run=run)


def _perceive(path: Path) -> dict:
    """One image's line state, its edges and its size."""
    from linefollow.common.imageio import read_image
    from linefollow.world import perception

    img = read_image(path)
    row = perception.middle_row(img)
    mask = perception.segment(row, channel_axis=row.ndim == 2)
    left, right = perception.edges(mask)
    state = int(perception.states_from_mask(mask))
    return {"file": str(path), "state": state, "name": perception.STATE_NAMES[state],
            "left": int(left), "right": int(right), "width": int(mask.shape[-1]),
            "height": int(img.shape[0]) if img.ndim > 1 else 1}


def run(args) -> int:
    results, failed = [], 0
    for f in args.files:
        try:
            res = _perceive(f)
        except LinefollowError as exc:   # one bad image: its line, and the others still run
            print(f"linefollow perceive: error: {exc}", file=sys.stderr)
            failed += 1
            continue
        results.append(res)
        if not args.json:
            print(f"{f}: {res['state']} {res['name']} (left {res['left']}, right {res['right']}, "
                  f"width {res['width']})")
    if args.json:
        print(json.dumps(results, indent=2))
    return 1 if failed else 0
