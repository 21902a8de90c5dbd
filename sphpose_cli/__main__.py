"""``python -m sphpose_cli`` is the CLI too (needed by ``torchrun -m sphpose_cli train``)."""

from sphpose_cli.cli.main import main

if __name__ == "__main__":
    main()
