"""Lazy re-exports for subpackages whose modules pull in heavy libraries (torch, matplotlib).

``names`` maps a public name to the module that defines it; the module is imported on first
access (PEP 562), so ``import kgrl.learn.reader`` does not import torch.
"""

from __future__ import annotations

import importlib


def lazy(package: str, names: dict[str, str]):
    """``(__getattr__, __dir__)`` for a package's ``__init__``."""

    def __getattr__(name: str):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(names[name]), name)

    def __dir__():
        return sorted(names)

    return __getattr__, __dir__
