"""The ``lagcons`` command: run scenario files, the paper's demo, checks and 3D playback.

``main(argv)`` returns the exit code (:data:`EXIT_CODES`): 0 on success; 1 on
an error (one line on stderr, no traceback: a bad file or value, a refused
output folder, a failed ``check``, a diverged run); 2 on a command-line error
(argparse); 128 + the signal's number when stopped by SIGINT (130), SIGTERM
(143) or SIGHUP (129), whenever the signal comes: the line says which output
folders are complete (the new output, moved in whole) and that the others are
untouched; no temporary file is left. ``lagcons play`` exits 0 when stopped
with Ctrl-C, its documented way to stop. ``--debug`` shows the traceback of an
error. Everything printed goes through :func:`printable`: names and values
never reach the terminal as escape sequences.

This module holds :func:`main`: the terminal's text, the stop signals and the exit
code. The command line is built in :mod:`lagcons.cli_parser`, the subcommands are in
:mod:`lagcons.cli_commands`.
"""

from __future__ import annotations

import re
import signal
import sys
import traceback
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType
from typing import Any, TextIO

from .cli_commands import _COMMANDS, DEMO_SCENARIOS
from .cli_parser import _parser
from .errors import LagconsError

__all__ = ["main", "printable", "DEMO_SCENARIOS", "EXIT_CODES"]

EXIT_CODES = {
    0: "success",
    1: "an error (one line on stderr): bad input, refused output, failed check, diverged run",
    2: "a command-line error",
    129: "stopped by SIGHUP",
    130: "stopped by SIGINT (Ctrl-C)",
    143: "stopped by SIGTERM",
}
"""What each exit code of ``lagcons`` means."""


#: characters a terminal acts on: C0 controls but newline and tab, DEL, C1 controls, and
#: the bidirectional overrides and isolates that reorder what is shown
_UNPRINTABLE = re.compile(
    "[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]"
)


def printable(text: str) -> str:
    """``text`` with every character a terminal would act on (escape sequences, carriage
    returns, backspaces, bidirectional overrides) written as ``\\xNN`` / ``\\uNNNN``."""
    return _UNPRINTABLE.sub(
        lambda m: f"\\x{ord(m[0]):02x}" if ord(m[0]) < 0x100 else f"\\u{ord(m[0]):04x}", text
    )


class _TerminalText:
    """A text stream that shows names and values as text: :func:`printable` on every
    write, except a carriage return that starts one (lagcons's progress lines)."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        head = "\r" if text.startswith("\r") else ""
        self._stream.write(head + printable(text[len(head) :]))
        return len(text)

    def __getattr__(self, name: str) -> Any:  # flush, isatty, fileno, encoding, ...
        return getattr(self._stream, name)


@contextmanager
def _terminal_text() -> Iterator[None]:
    """sys.stdout and sys.stderr as :class:`_TerminalText` for the block (then restored)."""
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _TerminalText(out), _TerminalText(err)  # type: ignore[assignment]
    try:
        yield
    finally:
        sys.stdout, sys.stderr = out, err


class _Stopped(BaseException):
    """SIGTERM or SIGHUP, raised in the main thread so that cleanup code runs."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _Interrupted(KeyboardInterrupt):
    """SIGINT: a KeyboardInterrupt (code that stops on Ctrl-C keeps working)."""

    signum = signal.SIGINT


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class _Signals:
    """The stop signals of one command: each is recorded; the first is raised in the main
    thread (:class:`_Interrupted`, :class:`_Stopped`) so that clean-up code runs, and
    raised again only if that one was swallowed (an exception raised inside a finalizer
    or an import is lost or turned into another). Whatever the command then does, its
    exit code and line are the signal's: :meth:`received` is checked at the end."""

    def __init__(self) -> None:
        self.seen: list[int] = []
        self.raising = False

    def handler(self, signum: int, frame: FrameType | None) -> None:
        from . import _io

        self.seen.append(signum)
        if _io.deferring():  # moving outputs into place, starting a cluster: after that
            _io.defer(signum)
            return
        if self.raising:
            return  # the clean-up of the first one is under way
        self.raising = True
        raise _Interrupted() if signum == signal.SIGINT else _Stopped(signum)

    def unraisable(self, hook: Any) -> Any:
        """A sys.unraisablehook that drops (and re-arms for) a swallowed stop."""

        def unraisable(info: Any) -> None:
            if isinstance(info.exc_value, (_Stopped, _Interrupted)):
                self.raising = False  # lost in a finalizer: the next signal raises again
                return
            hook(info)

        return unraisable

    @contextmanager
    def installed(self, for_exit: bool) -> Iterator[None]:
        """Our handlers for the block; then the signals are blocked, those pending are
        collected, and the old handlers come back. With ``for_exit`` (the process exits
        next) they are ignored instead, in every thread, through the interpreter's
        finalization (which resets handlers to the default but keeps SIG_IGN): a signal
        once the command is done can no longer kill the process without its line."""
        old: dict[signal.Signals, Any] = {}
        for stop in _STOP_SIGNALS:
            try:
                old[stop] = signal.signal(stop, self.handler)
            except (ValueError, OSError):  # not the main thread, or no such signal
                pass
        hook = sys.unraisablehook
        sys.unraisablehook = self.unraisable(hook)
        from . import _early

        self.seen.extend(_early.received)  # while Python was importing lagcons
        _early.received.clear()
        try:
            yield
        finally:
            self.raising = True  # from here on a signal is only recorded
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
            while (info := signal.sigtimedwait(_STOP_SIGNALS, 0)) is not None:
                self.seen.append(info.si_signo)
            for stop, handler in old.items():
                signal.signal(stop, signal.SIG_IGN if for_exit else handler)
            sys.unraisablehook = hook
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def received(self) -> int | None:
        """The first stop signal of the command, or None."""
        return self.seen[0] if self.seen else None


def _after_stop(command: str) -> str:
    """What a stopped command leaves, for its line: which outputs are complete."""
    from . import _phase

    if command == "play":
        return "the viewer is closed"
    if command == "sweep":
        return "the finished runs' rows are kept: rerun the command to continue"
    done = _phase.written()
    if not done:
        return "no output folder was changed (no partial output was kept)"
    where = ", ".join(repr(str(p)) for p in done)
    rest = (
        "; the other is untouched" if command == "demo" and len(done) < len(DEMO_SCENARIOS) else ""
    )
    return f"the new output is complete in {where}{rest}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lagcons`` console script; returns the exit code (:data:`EXIT_CODES`).

    Called without ``argv`` (the console script, ``python -m lagcons.cli``), the stop
    signals are ignored once the command is done and its line decided: the process
    exits with that code, never killed silently on its way out.
    """
    with _terminal_text():
        return _main(argv, for_exit=argv is None)


def _main(argv: Sequence[str] | None, *, for_exit: bool) -> int:
    from . import _phase

    args = _parser().parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    name = f"lagcons {args.command}"
    signals = _Signals()
    _phase.start()

    def fail(text: str) -> int:
        if debug:
            traceback.print_exc()
        print(f"{name}: error: {text}", file=sys.stderr, flush=True)
        return 1

    try:
        with signals.installed(for_exit):
            try:
                code = None if signals.seen else _COMMANDS[args.command](args)
            except (_Stopped, _Interrupted):
                code = None
            except BaseException as exc:  # caused by a stop signal inside an import, ...
                if not signals.seen and not isinstance(exc, KeyboardInterrupt):
                    raise
                code = None
    except LagconsError as exc:
        return fail(" ".join(str(exc).split()))
    except KeyboardInterrupt:  # a SIGINT raised outside our handler
        signals.seen.append(signal.SIGINT)
        code = None
    except MemoryError:
        return fail(
            "out of memory; record fewer samples (record_every), shorten t_final or run "
            "fewer robots"
        )
    except OSError as exc:
        where = f" {exc.filename!r}" if exc.filename else ""
        return fail(f"{exc.strerror or exc}{where}")
    except Exception as exc:  # a bug: still one line, with a way to see more
        return fail(
            f"internal error {type(exc).__name__}: {exc} (a bug in lagcons; rerun with "
            "--debug for the traceback)"
        )
    sig = signals.received()
    if sig is None:
        assert code is not None
        return code
    if args.command == "play" and sig == signal.SIGINT:  # its documented way to stop
        print("lagcons play: stopped; the viewer is closed", file=sys.stderr, flush=True)
        return 0
    what = (
        "interrupted (SIGINT)" if sig == signal.SIGINT else f"stopped by {signal.Signals(sig).name}"
    )
    print(f"{name}: {what}; {_after_stop(args.command)}", file=sys.stderr, flush=True)
    return 128 + sig


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
