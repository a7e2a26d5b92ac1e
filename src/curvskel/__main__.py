"""``python -m curvskel``: the command line, the same as the ``curvskel`` script."""

from .cli import console

if __name__ == "__main__":  # pragma: no cover - run as a program
    console()
