"""Shared pytest set-up: make the repository root importable.

The repository root holds the extension's own ``__init__.py`` (it re-exports
``register``/``unregister``), so pytest runs with ``--import-mode=importlib``
(see pyproject.toml) and the root is put on ``sys.path`` here, so that tests
can simply ``import parisian_addon``.
"""

import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent

if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))
