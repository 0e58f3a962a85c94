#!/usr/bin/env bash
# Fetches the MuJoCo C library that the `mujoco` cargo feature links against.
#
# mujoco-rs =7.0.0 carries pre-generated bindings for MuJoCo 3.17.0 exactly, so the library must be
# that version. It is taken out of the PyPI wheel `mujoco==3.17.0` (the wheel's shared library needs
# only glibc; no Python is used at run time). Nothing else in the project downloads anything.
# Idempotent: a second run with the library in place does nothing.
set -euo pipefail
cd "$(dirname "$0")/.."

MJ_VERSION=3.17.0
DEST=third_party/mujoco
LIB="$DEST/lib/libmujoco.so.$MJ_VERSION"

if [[ -s "$LIB" && -L "$DEST/lib/libmujoco.so" ]]; then
    echo "MuJoCo $MJ_VERSION already in $DEST/lib"
    exit 0
fi

PYTHON=${PYTHON:-python3}
mkdir -p "$DEST/wheel" "$DEST/lib"
# The flags pin the wheel, so the result does not depend on the local Python version.
"$PYTHON" -m pip download --quiet --no-deps --only-binary=:all: \
    --platform manylinux_2_28_x86_64 --python-version 3.11 \
    "mujoco==$MJ_VERSION" -d "$DEST/wheel"
"$PYTHON" - "$DEST" "$MJ_VERSION" <<'PY'
import glob, os, shutil, sys, zipfile
dest, ver = sys.argv[1], sys.argv[2]
whl = glob.glob(os.path.join(dest, "wheel", f"mujoco-{ver}-*.whl"))[0]
tmp = os.path.join(dest, "lib", f"libmujoco.so.{ver}.tmp")
with zipfile.ZipFile(whl) as z, z.open(f"mujoco/libmujoco.so.{ver}") as src, open(tmp, "wb") as out:
    shutil.copyfileobj(src, out)
os.replace(tmp, os.path.join(dest, "lib", f"libmujoco.so.{ver}"))
PY
rm -rf "$DEST/wheel"
# mujoco-rs's build script looks for a file named exactly `libmujoco.so`.
ln -sf "libmujoco.so.$MJ_VERSION" "$DEST/lib/libmujoco.so"
echo "MuJoCo $MJ_VERSION installed in $DEST/lib"
