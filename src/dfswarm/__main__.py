"""``python -m dfswarm``: the same as the ``dfswarm`` command."""

from .cli import main

if __name__ == "__main__":
    main(prog_name="dfswarm")
