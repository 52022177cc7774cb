"""``--follow-links``: trust the symbolic links of an input folder the user vouches for.

By default a link inside a bench or a scenes folder that leads out of it is
refused (:func:`unograsp.runs.inside`): a folder cloned from elsewhere can
carry a link to a private file that a model client would then upload. A
user who linked an image folder to another disk passes this flag.
"""

from __future__ import annotations

import argparse


def add_argument(p: argparse.ArgumentParser, folder: str) -> None:
    """Add ``--follow-links``, trusting the links inside ``folder`` (the flag's name for the input folder)."""
    p.add_argument("--follow-links", action="store_true",
                   help=f"follow symbolic links inside {folder} that lead out of it (links you made, e.g. an "
                        "image folder on another disk); without it they are refused")


def apply(args: argparse.Namespace, *roots: str | None) -> None:
    """Trust the links under ``roots`` when ``--follow-links`` was given (workers inherit it)."""
    from unograsp.runs import trust_links

    if getattr(args, "follow_links", False):
        for root in roots:
            if root:
                trust_links(root)
