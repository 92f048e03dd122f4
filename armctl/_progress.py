"""The one progress bar of armctl: tqdm on an interactive stderr, else silence.

``tqdm`` is optional (extra ``armctl[progress]``); without it, or when stderr
is not a terminal, or when the caller asks for quiet, :func:`progress`
returns a stand-in whose ``update``/``set_postfix``/``close`` do nothing, so
callers never test for None.
"""

from __future__ import annotations

import sys

__all__ = ["progress"]


class _Silent:
    """Stand-in for a tqdm bar that shows nothing."""

    def update(self, n=1):
        pass

    def set_postfix(self, *args, **kwargs):
        pass

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def progress(total, desc: str, unit: str = "it", quiet: bool = False, leave: bool = True):
    """A progress bar of ``total`` steps on stderr, shown only on a terminal.

    Parameters
    ----------
    total : int
        Number of steps.
    desc : str
        Label ("Monte Carlo", "optimize").
    unit : str, default "it"
        Unit of a step ("chunk", "it").
    quiet : bool, default False
        Never show a bar.
    leave : bool, default True
        Keep the finished bar on screen.

    Returns
    -------
    tqdm.tqdm or a silent stand-in
        Either way with ``update(n)``, ``set_postfix(**kw)`` and ``close()``.

    Examples
    --------
    >>> bar = progress(3, "demo", quiet=True)
    >>> bar.update(1); bar.close()
    """
    stream = sys.stderr
    if quiet or not getattr(stream, "isatty", lambda: False)():
        return _Silent()
    try:
        from tqdm.auto import tqdm
    except ImportError:  # optional extra armctl[progress]
        return _Silent()
    return tqdm(total=total, desc=desc, unit=unit, file=stream, leave=leave)
