#!/usr/bin/env bash
# Create .venv-blender (project root) with PyPI's bpy 4.5.x, for the Blender import tests
# (tests/test_blender.py runs tests/blender_probe.py with .venv-blender/bin/python).
#
# bpy 4.5 wheels exist for CPython 3.11 only and pin their own numpy, so bpy lives in its
# own venv, apart from the project's .venv. About 15 s and a 373 MB wheel.
# Does nothing when the venv is complete (its stamp file exists and bpy imports); a venv
# left half-built by an interrupted run has no stamp and is rebuilt.
#
# Environment: PY picks the interpreter (default: python3.11), BLENDER_VENV the folder.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV="${BLENDER_VENV:-.venv-blender}"
STAMP="$VENV/.bpy-installed"
BPY_SPEC='bpy>=4.5,<4.6'

bpy_version() { "$VENV/bin/python" -c 'import bpy; print(bpy.app.version_string)' 2>/dev/null; }

if [ -f "$STAMP" ] && v="$(bpy_version)"; then
    echo "blender_venv: $VENV already has bpy $v" >&2
    exit 0
fi

PY="${PY:-$(command -v python3.11 || true)}"
if [ -z "$PY" ]; then
    echo "blender_venv: bpy 4.5 needs Python 3.11; set PY=/path/to/python3.11" >&2
    exit 1
fi
ver="$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
if [ "$ver" != "3.11" ]; then
    echo "blender_venv: bpy 4.5 needs Python 3.11, $PY is $ver; set PY=/path/to/python3.11" >&2
    exit 1
fi

rm -rf "$VENV"
"$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check "$BPY_SPEC"
v="$(bpy_version)" || { echo "blender_venv: bpy installed but does not import" >&2; exit 1; }
touch "$STAMP"
echo "blender_venv: created $VENV with bpy $v" >&2
