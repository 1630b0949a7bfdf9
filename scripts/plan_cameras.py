"""Plan a camera network for a mesh: ``python scripts/plan_cameras.py --help``.

Also runs inside Blender: ``blender -b [file.blend] --python scripts/plan_cameras.py -- ARGS``.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from parisian_addon.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
