"""Shared set-up of the UI tests (the ``bpy`` wheel): the add-on registered for each module, a
fresh file around every test, and the helpers the tests share (``ui_helpers``)."""
import sys
from pathlib import Path

import bpy
import pytest

import parisian_addon

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="module", autouse=True)
def addon():
    parisian_addon.register()
    yield
    parisian_addon.unregister()


@pytest.fixture(autouse=True)
def fresh_file():
    bpy.ops.wm.read_homefile(app_template="")
    yield
    from parisian_addon.ui.jobs import scheduler
    scheduler.stop("end of test")
