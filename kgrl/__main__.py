"""``python -m kgrl`` = the ``kgrl`` command."""

from kgrl.cli import console

console()
