"""Progress reports of long runs: a tqdm bar on a terminal, plain log lines elsewhere.

On a terminal the bar redraws in place.  When the stream is a file or a pipe (a
log, CI, a batch job) a redrawn bar leaves carriage returns and, on close, blank
lines; there :class:`LogProgress` writes one self-contained line every
``interval`` seconds and one when the run ends, each with the count, the total
where one exists, the elapsed time and an estimate of the time left.
"""
from __future__ import annotations

import sys
import time

__all__ = ["progress_bar", "LogProgress", "NoProgress", "format_seconds"]


def format_seconds(s: float) -> str:
    """``s`` seconds as ``42 s``, ``3.5 min`` or ``2.1 h``.

    Parameters
    ----------
    s : float
        Seconds.

    Returns
    -------
    str

    Examples
    --------
    >>> format_seconds(42.0), format_seconds(210.0), format_seconds(7560.0)
    ('42 s', '3.5 min', '2.1 h')
    """
    if s < 100:
        return f"{s:.0f} s"
    if s < 6000:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


class NoProgress:
    """The interface of a bar that shows nothing (``--quiet``)."""

    n = 0.0
    total = None

    def update(self, n=1):
        """Count ``n`` more.

        Parameters
        ----------
        n : float
            How much more is done.
        """
        self.n += n

    def set_postfix_str(self, s="", refresh=True):
        """Set the text after the count.

        Parameters
        ----------
        s : str
            The text.
        refresh : bool
            Ignored here (tqdm's signature).
        """

    def set_postfix(self, **kw):
        """Set the text after the count from ``key=value`` pairs.

        Parameters
        ----------
        **kw
            Pairs shown as ``key=value``.
        """

    def refresh(self):
        """Show the current state (where it is shown)."""

    def close(self):
        """End the report."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class LogProgress(NoProgress):
    """A progress report as plain lines, for streams that are not terminals.

    Parameters
    ----------
    total : float or None
        The count at the end (None: unknown; no estimate of the time left).
    desc, unit : str
        What is counted, e.g. ``"compaction"`` and ``"stage"``.
    file : text stream
        Where the lines go.
    interval : float
        Least seconds between two lines (the last line is always written).
    fmt : str
        How the count is printed (``"{:.3g}"`` for simulated seconds).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> bar = LogProgress(total=4, desc="compaction", unit="stage", file=out, interval=1e9)
    >>> bar.update(4); bar.set_postfix_str("16 MPa"); bar.close()
    >>> out.getvalue().startswith("compaction: 4/4 stage (100%), ")
    True
    """

    def __init__(self, total=None, desc="", unit="it", file=None, interval=30.0, fmt="{:g}"):
        self.total = total
        self.desc, self.unit, self.file, self.interval, self.fmt = desc, unit, file or sys.stderr, interval, fmt
        self.n = 0.0
        self.postfix = ""
        self.t0 = time.monotonic()
        self.last = self.t0
        self.closed = False

    def _line(self) -> str:
        el = time.monotonic() - self.t0
        count = self.fmt.format(self.n)
        text = f"{self.desc}: {count}"
        if self.total:
            text += f"/{self.fmt.format(self.total)} {self.unit} ({min(self.n / self.total, 1.0):.0%})"
        else:
            text += f" {self.unit}"
        text += f", {format_seconds(el)}"
        if self.total and 0 < self.n < self.total:
            text += f", about {format_seconds(el * (self.total - self.n) / self.n)} left"
        if self.postfix:
            text += f"; {self.postfix}"
        return text

    def _maybe_write(self, force=False):
        now = time.monotonic()
        if force or now - self.last >= self.interval:
            self.last = now
            print(self._line(), file=self.file, flush=True)

    def update(self, n=1):
        """Count ``n`` more; writes a line when ``interval`` seconds have passed since the last.

        Parameters
        ----------
        n : float
            How much more is done.
        """
        self.n += n
        self._maybe_write()

    def set_postfix_str(self, s="", refresh=True):
        """Set the text after the count.

        Parameters
        ----------
        s : str
            The text.
        refresh : bool
            Ignored here (tqdm's signature).
        """
        self.postfix = str(s)

    def set_postfix(self, **kw):
        """Set the text after the count from ``key=value`` pairs.

        Parameters
        ----------
        **kw
            Pairs shown as ``key=value``.
        """
        self.postfix = ", ".join(f"{k}={v}" for k, v in kw.items())

    def refresh(self):
        """Write a line if ``interval`` seconds have passed since the last."""
        self._maybe_write()

    def close(self):
        """Write the last line (once)."""
        if not self.closed:
            self.closed = True
            self._maybe_write(force=True)


def progress_bar(*, total=None, desc="", unit="it", show=True, file=None, leave=True,
                 interval=30.0, fmt="{:g}", bar_format=None):
    """A progress report fit for where it goes.

    Parameters
    ----------
    total : float or None
        The count at the end, where one is known (it gives the time-left estimate).
    desc, unit : str
        What is counted.
    show : bool
        False gives a :class:`NoProgress` (``--quiet``).
    file : text stream, optional
        Default ``sys.stderr``.
    leave : bool
        Whether a terminal bar stays on screen when closed.
    interval : float
        Seconds between two log lines off a terminal.
    fmt : str
        Format of the count in the log lines.
    bar_format : str, optional
        tqdm's ``bar_format`` for the terminal bar.

    Returns
    -------
    tqdm.tqdm, LogProgress or NoProgress
        All three have ``update``, ``set_postfix_str``, ``set_postfix``, ``n`` and ``close``.
    """
    if not show:
        return NoProgress()
    stream = file or sys.stderr
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty():
        from tqdm import tqdm

        kw = {"bar_format": bar_format} if bar_format else {}
        return tqdm(total=total, desc=desc, unit=unit, file=stream, leave=leave, dynamic_ncols=True, **kw)
    return LogProgress(total=total, desc=desc, unit=unit, file=stream, interval=interval, fmt=fmt)
