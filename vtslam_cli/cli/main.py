"""Entry point: registers every command and maps known errors to one line and an exit code."""

from __future__ import annotations

import importlib
import sys
import traceback
from collections.abc import Sequence

import typer

from vtslam_cli.allocator import retain_freed_memory
from vtslam_cli.cli.app import app, err_console
from vtslam_cli.errors import VtslamError
from vtslam_cli.io.write_errors import file_system_error, is_write_error

#: Command modules in pipeline order, which is the order ``vtslam --help`` lists them in.
COMMAND_MODULES = (
    "simulate_cmd", "train_cmd", "frames_cmd", "embed_cmd", "segment_cmd", "graph_cmd", "align_cmd",
    "semantic_cmd", "run_cmd", "batch_cmd", "demo_cmd", "vpr_cmd", "suite_cmd",
)
for _module in COMMAND_MODULES:
    importlib.import_module(f"vtslam_cli.cli.{_module}")

# typer >= 0.29 carries its own copy of click and raises its own exceptions; click may still be installed beside
# it (ray and spark-dsg bring it), so typer's own are tried first, click's only for a typer that runs on click
try:
    from typer import Abort as _Abort
    from typer import Exit as _Exit
    from typer import TyperException as _UsageProblem
except ImportError:  # pragma: no cover - depends on the installed typer
    from click.exceptions import Abort as _Abort
    from click.exceptions import ClickException as _UsageProblem
    from click.exceptions import Exit as _Exit

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 no match, 2 bad input, 130 interrupted).

    A write the file system refuses (no space, read-only, no permission) is bad input too: one line.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    retain_freed_memory()
    command = typer.main.get_command(app)
    try:
        returned = command.main(args=args, prog_name="vtslam", standalone_mode=False)
    except _Exit as exc:
        return int(exc.exit_code)
    except _UsageProblem as exc:
        exc.show()
        return int(exc.exit_code)
    except (KeyboardInterrupt, _Abort):
        err_console.print("vtslam: interrupted")
        return 130
    except VtslamError as exc:
        return _report(exc, debug, exc.exit_code)
    except OSError as exc:
        if not is_write_error(exc):
            raise
        return _report(file_system_error(exc), debug, 2, cause=exc)
    return returned if isinstance(returned, int) else 0


def _report(exc: VtslamError, debug: bool, code: int, cause: BaseException | None = None) -> int:
    """Print the error's first line (after its traceback with ``--debug``) and return its exit code."""
    if debug:
        traceback.print_exception(cause or exc)
    message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    err_console.print(f"vtslam: error: {message}", markup=False, highlight=False, soft_wrap=True)
    return code


def entry() -> None:
    """Console-script entry point."""
    sys.exit(main())
