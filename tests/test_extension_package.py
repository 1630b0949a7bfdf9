"""The repository packs, validates and installs as a Blender extension.

Everything here runs Blender's own tools, from the ``bpy`` wheel: the manifest
validator and the builder that ``blender --command extension validate|build``
runs, and ``bpy.ops.extensions.package_install_files`` in a separate Python
process whose Blender user resources live in a temporary folder.
"""

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "parisian_addon"
EXTENSION_ID = "parisian_camera_planner"


def _blender_ext_cli():
    spec = importlib.util.find_spec("bpy")
    assert spec is not None and spec.origin, (
        f"bpy is not importable from {sys.executable}; run `make venv`"
    )
    cli = Path(spec.origin).parent / "5.0" / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    assert cli.is_file(), f"Blender's extension CLI not found at {cli}"
    return cli


def _run(cmd, timeout=120, **kwargs):
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kwargs)
    diag = (
        f"command: {' '.join(map(str, cmd))}\nexit status: {proc.returncode}\n"
        f"--- stdout ---\n{proc.stdout}\n--- stderr ---\n{proc.stderr}"
    )
    return proc, diag


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("dist")
    proc, diag = _run(
        [sys.executable, _blender_ext_cli(), "build", "--source-dir", REPO_ROOT, "--output-dir", out_dir]
    )
    assert proc.returncode == 0, diag
    zips = sorted(out_dir.glob("*.zip"))
    assert len(zips) == 1, f"expected one zip in {out_dir}, found {zips}\n{diag}"
    return zips[0]


def test_manifest_validates():
    proc, diag = _run([sys.executable, _blender_ext_cli(), "validate", REPO_ROOT])
    assert proc.returncode == 0, diag
    assert "Success" in proc.stdout, diag


def _package_py_files_on_disk():
    files = set()
    for path in (REPO_ROOT / PACKAGE).rglob("*.py"):
        rel = path.relative_to(REPO_ROOT)
        # The manifest excludes __pycache__/ and dotfiles; those are not expected in the zip.
        if any(part == "__pycache__" or part.startswith(".") for part in rel.parts):
            continue
        files.add(rel.as_posix())
    return files


def test_build_packs_the_package_and_nothing_else(built_zip):
    with zipfile.ZipFile(built_zip) as zf:
        names = set(zf.namelist())
    listing = "\n".join(sorted(names))

    for required in ("blender_manifest.toml", "__init__.py", "LICENSE", f"{PACKAGE}/__init__.py"):
        assert required in names, f"{required} missing from {built_zip.name}:\n{listing}"

    on_disk = _package_py_files_on_disk()
    assert f"{PACKAGE}/__init__.py" in on_disk
    missing = sorted(on_disk - names)
    assert not missing, f"package files missing from the zip: {missing}\nzip contents:\n{listing}"

    unwanted = sorted(
        n for n in names
        if n.split("/")[0] in ("tests", "scripts", "docs", "results", "dist", "Makefile")
        or any(part.startswith(".") or part == "__pycache__" for part in n.split("/"))
        or n.endswith((".pyc", ".zip", ".blend1"))
    )
    assert not unwanted, f"files that should be excluded were packed: {unwanted}"


INSTALL_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    import bpy

    zip_path, ext_id = sys.argv[1], sys.argv[2]
    result = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True
    )
    addons = sorted(bpy.context.preferences.addons.keys())
    # Repositories are keyed by display name ("User Default"); match the module name.
    repo = next((r for r in bpy.context.preferences.extensions.repos if r.module == "user_default"), None)
    install_dir = os.path.join(repo.directory, ext_id) if repo else None
    module = next((k for k in addons if k.endswith(ext_id)), None)
    print("RESULT " + json.dumps({
        "operator": sorted(result),
        "addons": addons,
        "module": module,
        "imported": module in sys.modules if module else False,
        "repo_dir": repo.directory if repo else None,
        "install_dir": install_dir,
        "installed_files": sorted(
            os.path.relpath(os.path.join(d, f), install_dir)
            for d, _, fs in os.walk(install_dir) for f in fs
        ) if install_dir and os.path.isdir(install_dir) else [],
    }))
    """
)


def test_zip_installs_and_enables(built_zip, tmp_path):
    user_resources = tmp_path / "blender_user"
    user_resources.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user_resources))
    proc, diag = _run(
        [sys.executable, "-c", INSTALL_SCRIPT, str(built_zip), EXTENSION_ID], env=env, cwd=tmp_path
    )
    assert proc.returncode == 0, diag
    lines = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
    assert lines, diag
    info = json.loads(lines[-1][len("RESULT "):])
    diag = f"{diag}\n--- parsed ---\n{json.dumps(info, indent=2)}"

    assert info["operator"] == ["FINISHED"], diag
    assert info["module"] is not None, f"no enabled add-on ending with {EXTENSION_ID!r}\n{diag}"
    assert info["imported"], diag

    install_dir = Path(info["install_dir"]).resolve()
    assert install_dir.is_relative_to(user_resources.resolve()), (
        f"installed outside BLENDER_USER_RESOURCES: {install_dir}\n{diag}"
    )
    for rel in ("blender_manifest.toml", "__init__.py", f"{PACKAGE}/__init__.py"):
        assert (install_dir / rel).is_file(), f"{rel} not installed under {install_dir}\n{diag}"
    assert set(_package_py_files_on_disk()) <= set(info["installed_files"]), diag
