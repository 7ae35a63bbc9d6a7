"""Entry point of the ``snn-deploy`` console script.

Subcommands are discovered from ``snn_deploy.cli.commands``: adding a module there adds a command,
and no command exists before its module does.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import click

from snn_deploy import __version__
from snn_deploy.errors import UserError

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

    compile a checkpoint, verify the Lava simulation against the bit-exact emulator, stream a
    scan through the deployment and tabulate its energy and latency.
    """


def main(argv: list[str] | None = None) -> None:
    try:
        cli.main(args=argv, prog_name="snn-deploy", standalone_mode=False)
    except UserError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code if exc.exit_code != 2 else 1)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)


if __name__ == "__main__":
    main()
