"""The stable entry point of ``lerobot-mila-collect``: re-exports :mod:`lerobot_mila.data.collection`.

The console script ``lerobot-mila-collect`` is ``lerobot_mila.data.collect:main`` and this module
keeps the names importable from ``lerobot_mila.data.collect``; the code lives in the package
:mod:`lerobot_mila.data.collection`, one module per concept (see its docstring).
"""

from __future__ import annotations

from lerobot_mila.data.collection import *  # noqa: F403
from lerobot_mila.data.collection import __all__ as _public
from lerobot_mila.data.collection import main
from lerobot_mila.data.collection.collector import _Stop  # noqa: F401  (the interruption tests use it)

__all__ = [*_public]

if __name__ == "__main__":
    raise SystemExit(main())
