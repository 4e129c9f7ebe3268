"""``python -m dfswarm``: the same as the ``dfswarm`` command."""

from .apps.cli import main

if __name__ == "__main__":
    main(prog_name="dfswarm")
