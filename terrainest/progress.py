"""Progress on standard error for long commands: a tqdm bar on a terminal, nothing otherwise.

A bar is shown only when the stream is a terminal and the user did not ask for quiet (the
``--quiet`` flag of ``terrainest bench`` and ``terrainest train``), so logs, pipes and
``--json`` output stay free of control characters. Work is described as stages: each call of
`Stages.stage` finishes the stage before it and names the one that starts.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import IO, Any, Iterator

__all__ = ["Stages", "stages", "shows_progress"]


def shows_progress(stream: IO[str] | None = None, *, quiet: bool = False) -> bool:
    """Whether a progress bar goes to `stream` (default standard error): a terminal, not quiet."""
    stream = sys.stderr if stream is None else stream
    if quiet:
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class Stages:
    """Stages of a long job, shown as a tqdm bar (or not at all when `bar` is None).

    Parameters
    ----------
    bar : tqdm.tqdm or None
        The bar to drive; None shows nothing (the methods still count the stages).
    """

    def __init__(self, bar: Any = None) -> None:
        self.bar = bar
        self.done = 0
        self.current: str | None = None

    def stage(self, label: str) -> None:
        """Finish the running stage (if any) and start the stage called `label`."""
        self._finish()
        self.current = label
        if self.bar is not None:
            self.bar.set_postfix_str(label, refresh=True)

    def _finish(self) -> None:
        if self.current is not None:
            self.done += 1
            if self.bar is not None:
                self.bar.update(1)
        self.current = None

    def close(self) -> None:
        """Finish the running stage and close the bar."""
        self._finish()
        if self.bar is not None:
            self.bar.close()


@contextmanager
def stages(total: int | None, *, desc: str, quiet: bool = False,
           stream: IO[str] | None = None) -> Iterator[Stages]:
    """A `Stages` for a job of `total` stages, shown on `stream` when `shows_progress` says so.

    Parameters
    ----------
    total : int or None
        Number of stages (None: unknown, the bar counts without a total).
    desc : str
        Text before the bar (the command's name, say).
    quiet : bool
        Show nothing whatever the stream.
    stream : file, optional
        Where the bar goes; default standard error.
    """
    stream = sys.stderr if stream is None else stream
    bar = None
    if shows_progress(stream, quiet=quiet):
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc, unit="stage", file=stream, leave=False,
                   bar_format="{desc}: {n_fmt}/{total_fmt} [{elapsed}]{postfix}")
    job = Stages(bar)
    try:
        yield job
    finally:
        job.close()
