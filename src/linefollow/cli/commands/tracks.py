"""``linefollow tracks``: list the built-in tracks, or draw one as a PNG map."""

from __future__ import annotations

from pathlib import Path

from linefollow.options import add_track_options, load_track_from


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text)
    p.add_argument("--png", type=_png, default=None, metavar="FILE",
                   help="draw --track as a map to this PNG: axes in metres, the line, its "
                        "direction, every start pose numbered (needs the plot extra)")
    add_track_options(p, default=None)
    p.set_defaults(run=run)


def _png(text: str) -> Path:
    """--png's file: a .png (matplotlib picks the format by the name's ending) of a UTF-8 name."""
    import argparse

    from linefollow.argtypes import out_path

    if Path(text).suffix.lower() != ".png":
        raise argparse.ArgumentTypeError(f"{text!r} is not a .png file name")
    return out_path(text)


def run(args) -> int:
    from linefollow.world.track import BUILTIN, load_track, track_names

    if args.track is not None and args.png is None:   # one track: its description
        print(load_track_from(args).describe())
        return 0
    if args.png is not None:
        from linefollow.records.rundir import check_file
        from linefollow.tools.plotting import other_line_note, plot_track

        check_file(args.png, "--png")   # before the track is built and drawn
        track = load_track_from(args)
        plot_track(track, args.png)
        print(f"wrote {args.png} ({track.describe()}, every one drawn and numbered)")
        note = other_line_note(track)
        if note:
            print(note)
        return 0
    for name in BUILTIN:
        print(load_track(name).describe())
    print("also: " + ", ".join(track_names()[len(BUILTIN):]))
    return 0
