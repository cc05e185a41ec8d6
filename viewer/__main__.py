"""`python -m viewer ...` is the `viewer` command."""

from viewer.cli import entry

if __name__ == "__main__":
    entry()
