"""The ``sphflume`` command's entry point.

It lives outside the ``sphflume`` package so that it runs before that package loads: loading
numpy, h5py and the engine takes about a second, and a Ctrl-C (or SIGTERM) in that second would
otherwise end in a KeyboardInterrupt traceback. Here it ends with exit 130 and one line, as a
signal before the first step does once the command is running (sphflume.cli).
"""

from __future__ import annotations

import signal
import sys


def _interrupted(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main() -> int:
    previous = signal.signal(signal.SIGTERM, _interrupted)
    try:
        from sphflume.cli import main as cli_main
    except KeyboardInterrupt:
        print("sphflume: interrupted", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    try:
        return cli_main()
    except KeyboardInterrupt:  # landed before cli.main installed its own handlers
        print("sphflume: interrupted", file=sys.stderr)
        return 130
