"""``linefollow train``: learn on the embedded simulator and write a run folder
(``tools.train``); ``--seeds`` trains several seeds at once (``sweeps.seeds``)."""

from __future__ import annotations

from linefollow.tools import train as training


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text,
                       description="Learn on the embedded simulator; writes a run folder.")
    training.add_options(p)
    p.set_defaults(run=run)


def run(args) -> int:
    training.prepare(args)
    if getattr(args, "seeds", None) is not None:
        from linefollow.sweeps.seeds import run_seeds

        return run_seeds(args)
    return training.train(args)
