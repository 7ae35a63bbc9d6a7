"""Entry point of the ``snn-deploy`` console script.

Subcommands are discovered from ``snn_deploy.cli.commands``: adding a module there adds a command,
and no command exists before its module does.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pkgutil
import signal
import sys
import threading

import click

from snn_deploy import __version__
from snn_deploy.errors import UserError, resource_message
from snn_deploy.fsutil import defer_signal

_COMMANDS_PKG = "snn_deploy.cli.commands"


def _command_modules() -> list[str]:
    pkg = importlib.import_module(_COMMANDS_PKG)
    return sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))


class _DiscoveredGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name.replace("_", "-") for name in _command_modules()]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        module_name = name.replace("-", "_")
        if module_name not in _command_modules():
            return None
        module = importlib.import_module(f"{_COMMANDS_PKG}.{module_name}")
        return module.command


@click.group(cls=_DiscoveredGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="snn-deploy")
def cli() -> None:
    """Deploy SpikeCloudNet split between Loihi 2 and a host CPU/GPU.

    Compile a checkpoint, verify the Lava simulation against the bit-exact emulator, stream a
    scan through the deployment and tabulate its energy and latency.
    """


DEBUG_ENV = "SNN_DEPLOY_DEBUG"


class Interrupted(KeyboardInterrupt):
    """SIGTERM, SIGHUP or SIGINT, raised like Ctrl-C so that the same clean-up runs (Lava
    stopped, its children ended, temporary directories removed); the command exits
    128 + the signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _ChildInterrupted(SystemExit):
    """The same signal in a forked child (a Lava worker, multiprocessing's manager): exit
    through ``SystemExit`` so that its finalizers remove its temporary state."""


_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
_OWNER_PID: int | None = None
_caught: list[int] = []  # the signal that is ending the command, once one came
_handled: list[int] = []  # the signals the CLI handles (not those the caller ignored)


def _on_signal(signum, _frame) -> None:
    child = os.getpid() != _OWNER_PID
    if not child:
        if defer_signal(signum):  # native code is writing a file, or a swap is under way
            return
    for sig in _SIGNALS:
        # the command cleans up once: a second signal must not cut that short (SIGKILL still
        # works); a child's second signal (the parent ending it) kills it outright. A signal
        # the caller ignored (nohup) is not handled here at all
        with contextlib.suppress(ValueError, OSError):
            if signal.getsignal(sig) is not signal.SIG_IGN:
                signal.signal(sig, signal.SIG_DFL if child else signal.SIG_IGN)
    if child:
        raise _ChildInterrupted(128 + signum)
    _caught.append(signum)
    raise Interrupted(signum)


def _unraisable(hook):
    """A handler's exception is swallowed where Python cannot raise (an at-fork hook, a
    ``__del__``): deliver the signal again, so it is raised at the next ordinary line."""

    def handle(unraisable) -> None:
        exc = unraisable.exc_value
        if isinstance(exc, _ChildInterrupted):
            os.kill(os.getpid(), int(exc.code) - 128)  # default action now: end this child
            return
        if isinstance(exc, Interrupted):
            signum = exc.signum
            _caught.clear()  # not raised: it is delivered again
            for sig in _handled:
                with contextlib.suppress(ValueError, OSError):
                    signal.signal(sig, _on_signal)
            # from another thread, a moment later: here it would be raised inside this hook
            timer = threading.Timer(0.05, os.kill, (os.getpid(), signum))
            timer.daemon = True
            timer.start()
            return
        hook(unraisable)

    return handle


def _install_signal_handlers() -> dict:
    global _OWNER_PID
    _OWNER_PID = os.getpid()
    _caught.clear()
    _handled.clear()
    previous = {}
    for sig in _SIGNALS:
        try:
            if signal.getsignal(sig) is signal.SIG_IGN:
                continue  # ignored by the caller (nohup, a background job): it stays ignored
            previous[sig] = signal.signal(sig, _on_signal)
            _handled.append(sig)
        except (ValueError, OSError):  # not the main thread, or not a POSIX signal here
            pass
    if previous:
        previous["unraisablehook"] = sys.unraisablehook
        sys.unraisablehook = _unraisable(sys.unraisablehook)
    return previous


def _interrupted_by(exc: BaseException) -> int | None:
    """The signal behind ``exc`` (an ``Interrupted`` in its chain of causes), or None."""
    seen, steps = exc, 0
    while seen is not None and steps < 100:
        if isinstance(seen, Interrupted):
            return seen.signum
        seen, steps = seen.__cause__ or seen.__context__, steps + 1
    return None


def _interrupt_signal(exc: BaseException) -> int:
    """The signal behind an Abort (click wraps KeyboardInterrupt), SIGINT by default."""
    signum = _interrupted_by(exc)
    return signal.SIGINT if signum is None else signum


def _internal_error(exc: BaseException) -> str:
    resource = resource_message(exc)
    if resource is not None:
        return resource
    text = str(exc).strip().splitlines()
    detail = f": {text[0][:300]}" if text else ""
    return (
        f"internal error ({type(exc).__name__}{detail}); this is a bug in snn-deploy: please "
        f"file a bug report with the command line and this message (rerun with {DEBUG_ENV}=1 "
        "for the traceback)"
    )


def _click_message(exc: click.ClickException) -> str:
    """A click usage error on one line, with where to read the command's options."""
    message = " ".join(exc.format_message().split())
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, click.UsageError) and ctx is not None:
        message += f" (see '{ctx.command_path} --help')"
    return message


def _say_error(message: str) -> None:
    """``error: ...`` at the start of a line: a progress bar (tqdm) ends its line with ``\r``
    only, so after one a log would show the error glued to the bar."""
    prefix = ""
    if "tqdm" in sys.modules:
        prefix = "\r\033[K" if sys.stderr.isatty() else "\n"
    click.echo(f"{prefix}error: {message}", err=True)


def main(argv: list[str] | None = None) -> None:
    run_command(cli, argv, "snn-deploy")


def run_command(command: click.Command, argv: list[str] | None, prog_name: str) -> None:
    """Run a click ``command`` as a user command: what ``snn-deploy`` and the user scripts in
    ``scripts/`` share (one place): every ``UserError`` and usage error as one ``error:`` line
    (exit 1), anything else one internal-error line (``SNN_DEPLOY_DEBUG=1``: the traceback), a
    full stdout or disk named, SIGTERM / SIGHUP / SIGINT raised like Ctrl-C so the same clean-up
    runs (exit 128 + signal). Returns when the command succeeded."""
    previous = _install_signal_handlers()
    try:
        command.main(args=argv, prog_name=prog_name, standalone_mode=False)
    except UserError as exc:
        _say_error(str(exc))
        sys.exit(1)
    except click.exceptions.Abort as exc:
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, EOFError):  # click turns any EOFError into Abort: not a Ctrl-C
            if os.environ.get(DEBUG_ENV):
                raise
            _say_error(_internal_error(cause))
            sys.exit(1)
        signum = _interrupt_signal(exc)
        name = signal.Signals(signum).name
        click.echo("aborted" if signum == signal.SIGINT else f"interrupted by {name}", err=True)
        sys.exit(128 + signum)
    except click.ClickException as exc:
        _say_error(_click_message(exc))
        sys.exit(exc.exit_code if exc.exit_code != 2 else 1)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except Interrupted as exc:  # raised outside click's invocation
        click.echo(f"interrupted by {signal.Signals(exc.signum).name}", err=True)
        sys.exit(128 + exc.signum)
    except Exception as exc:  # the net under the validation: never a traceback for a user
        # a signal wrapped by Python (``__set_name__``), or replaced by a native library that
        # turns any error of its own conversions into one of its own (matplotlib's "Invalid
        # affine transformation matrix"): the command was interrupted, not broken
        signum = _interrupted_by(exc)
        if signum is None and _caught:
            signum = _caught[0]
        if signum is not None:
            click.echo(f"interrupted by {signal.Signals(signum).name}", err=True)
            sys.exit(128 + signum)
        if os.environ.get(DEBUG_ENV):
            raise
        _say_error(_internal_error(exc))
        sys.exit(1)
    finally:
        hook = previous.pop("unraisablehook", None)
        if hook is not None:
            sys.unraisablehook = hook
        if not _caught:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        # after a signal the process is ending: the handlers stay ignored, so a second signal
        # cannot cut short the exit's own clean-up (multiprocessing's finalizers, Lava's
        # children joined, temporary directories removed)


if __name__ == "__main__":
    main()
