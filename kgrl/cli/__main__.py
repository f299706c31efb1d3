"""``python -m kgrl.cli``: the ``kgrl`` command."""

from kgrl.cli import console

console()
