"""The ``sphpose`` command line: one typer app, one module per command group.

Command modules are imported here; each keeps heavy imports inside its functions.
"""

from __future__ import annotations

import typer

from sphpose_cli.cli.common import OneLineGroup

app = typer.Typer(
    name="sphpose",
    cls=OneLineGroup,
    help="6DoF object pose estimation by spatial feature mapping: prepare datasets, train, "
    "infer, and score any method's poses with one evaluator.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)

prepare_app = typer.Typer(help="Convert or render a dataset into sphpose's BOP layout.",
                          no_args_is_help=True)
app.add_typer(prepare_app, name="prepare")


def _register() -> None:
    # Each module registers its commands on `app` or `prepare_app` at import.
    from sphpose_cli.cli import (  # noqa: F401
        ablate_cmd,
        eval_cmd,
        infer_cmd,
        mnist_cmd,
        prepare_real,
        prepare_synthetic,
        train_cmd,
    )


_register()


def main() -> None:
    """Console-script entry point (usage errors and faults: one line, exit 2; see cli/common.py)."""
    app()


if __name__ == "__main__":
    main()
