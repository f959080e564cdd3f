#!/usr/bin/env bash
# make setup: everything the stack needs, from the package registries only. Idempotent.
#
# Steps (each skipped when its inputs did not change since it last succeeded; the stamps
# live in .venv/.stamps):
#   1. Debian packages (only those missing): cmake, g++, make, libusb-1.0-0 (open3d), and
#      libegl1, libegl-mesa0, libgl1-mesa-dri (sim_node's camera: OpenGL through EGL, llvmpipe without a GPU).
#   2. .venv on Python 3.11.
#   3. Python distributions: requirements/requirements.txt pinned by constraints.txt,
#      then the prefix baked into the ros-jazzy wheels is rewritten (tools/fix_ros_prefix.py).
#   4. contact_interfaces generated with rosidl and installed into the venv (plain CMake).
#   5. The standard interface packages the wheels lack (src/vendor: control_msgs, tf2_msgs) built
#      the same way, only where the system has none: skipped whenever `import <pkg>` resolves
#      outside the venv (e.g. /opt/ros/jazzy sourced), so a real one is never shadowed.
#   6. The Python packages under src/ installed editable: node executables on the venv's
#      PATH under the names `ros2 run` uses.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMPS="$VENV/.stamps"
PY_PACKAGES=(contact_common contact_geometry contact_perception contact_planner contact_net hand_controller sim_bridge contact_description)

log() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }
die() { printf '[setup] error: %s\n' "$*" >&2; exit 1; }

# Hash of the given files/folders' contents (paths sorted, names included).
digest() {
    (cd "$ROOT" && find "$@" -type f ! -name '*.pyc' ! -path '*/__pycache__/*' -print0 2>/dev/null \
        | sort -z | xargs -0 sha256sum) | sha256sum | cut -d' ' -f1
}
fresh() { [[ -f "$STAMPS/$1" && "$(cat "$STAMPS/$1")" == "$2" ]]; }
stamp() { mkdir -p "$STAMPS"; printf '%s' "$2" > "$STAMPS/$1"; }

# ---------------------------------------------------------------- 1. Debian packages
need_deb=()
command -v cmake >/dev/null || need_deb+=(cmake)
command -v g++ >/dev/null || need_deb+=(g++)
command -v make >/dev/null || need_deb+=(make)
dpkg -s libusb-1.0-0 >/dev/null 2>&1 || need_deb+=(libusb-1.0-0)
for deb in libegl1 libegl-mesa0 libgl1-mesa-dri; do
    dpkg -s "$deb" >/dev/null 2>&1 || need_deb+=("$deb")
done
if ((${#need_deb[@]})); then
    if [[ $(id -u) -ne 0 ]]; then
        die "missing Debian packages: ${need_deb[*]} (run: sudo apt-get install -y ${need_deb[*]})"
    fi
    log "installing Debian packages: ${need_deb[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${need_deb[@]}" >/dev/null
fi

# ---------------------------------------------------------------- 2. venv
PYTHON="${PYTHON:-}"
if [[ -z "$PYTHON" ]]; then
    for candidate in python3.11 python3; do
        if command -v "$candidate" >/dev/null \
            && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
            PYTHON="$(command -v "$candidate")"
            break
        fi
    done
fi
[[ -n "$PYTHON" ]] || die "Python 3.11 not found (the ros-jazzy wheels are built for CPython 3.11)"
if [[ ! -x "$VENV/bin/python" ]] \
    || ! "$VENV/bin/python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
    log "creating $VENV with $PYTHON"
    rm -rf "$VENV"
    "$PYTHON" -m venv "$VENV"
fi
# The ros wheels' bootstrapper re-execs Python to set these; set them once instead.
export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH"
SITE="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
ORIG_LD_LIBRARY_PATH="${LD_LIBRARY_PATH:-}"
ros_library_path() {  # the venv's lib + every ros_*.libs folder (they exist only after the pip step)
    local path="$VENV/lib" d
    for d in "$SITE"/ros_*.libs; do
        if [[ -d $d ]]; then path+=":$d"; fi
    done
    printf '%s%s' "$path" "${ORIG_LD_LIBRARY_PATH:+:$ORIG_LD_LIBRARY_PATH}"
}
LD_LIBRARY_PATH="$(ros_library_path)"
export LD_LIBRARY_PATH _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)

# ---------------------------------------------------------------- 3. Python distributions
req_hash="$(digest requirements)"
if ! fresh pip "$req_hash"; then
    log "installing Python distributions (requirements/constraints.txt)"
    mkdir -p "$ROOT/build"
    "${PIP[@]}" install -c "$ROOT/requirements/constraints.txt" -r "$ROOT/requirements/requirements.txt" \
        >"$ROOT/build/pip.log" 2>&1 \
        || { grep -v '^WARNING: Location' "$ROOT/build/pip.log" | tail -30; die "pip install failed (log: build/pip.log)"; }
    "$VENV/bin/python" "$ROOT/tools/fix_ros_prefix.py"
    rm -f "$STAMPS/interfaces" "$STAMPS/control_msgs" "$STAMPS/tf2_msgs"  # rebuilt against the new wheels
    stamp pip "$req_hash"
fi
LD_LIBRARY_PATH="$(ros_library_path)"

# ---------------------------------------------------------------- 4. interface packages
# build_interfaces NAME SRC: rosidl-generate an ament_cmake package and install it into the venv
# (plain CMake, nothing to source afterwards); skipped while SRC is unchanged.
build_interfaces() {
    local name="$1" src="$2" hash build
    hash="$(digest "$src")"
    fresh "$name" "$hash" && return 0
    log "building $name ($src) with rosidl"
    build="$ROOT/build/venv/$name"
    rm -rf "$build" && mkdir -p "$build"
    cmake -S "$ROOT/$src" -B "$build" \
        -DCMAKE_PREFIX_PATH="$VENV" -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF >"$build.log" 2>&1 \
        || { tail -30 "$build.log"; die "cmake configure of $name failed (log: $build.log)"; }
    cmake --build "$build" -j"$(nproc)" >>"$build.log" 2>&1 \
        || { tail -30 "$build.log"; die "build of $name failed (log: $build.log)"; }
    cmake --install "$build" >>"$build.log" 2>&1 || die "install of $name failed (log: $build.log)"
    stamp "$name" "$hash"
}

build_interfaces interfaces src/contact_interfaces

# ---------------------------------------------------------------- 5. vendored interfaces (where missing)
# src/vendor/<pkg> holds standard ROS interface packages the wheels lack (control_msgs, tf2_msgs),
# built from their upstream definitions.  Never shadow a real one: if `import <pkg>.<probe>`
# resolves outside the venv (e.g. /opt/ros/jazzy is sourced), the copy is not built.
venv_real="$(realpath "$VENV")"
for vendored in control_msgs:action tf2_msgs:msg; do
    pkg="${vendored%%:*}" probe="${vendored#*:}"
    origin="$("$VENV/bin/python" -c "import os, $pkg.$probe as m; print(os.path.realpath(m.__file__))" \
        2>/dev/null || true)"
    if [[ -n "$origin" && "$origin" != "$venv_real"/* ]]; then
        log "$pkg found outside the venv ($origin): not building src/vendor/$pkg"
        continue
    fi
    [[ -n "$origin" ]] || rm -f "$STAMPS/$pkg"  # installed files gone: build again
    build_interfaces "$pkg" "src/vendor/$pkg"
done

# ---------------------------------------------------------------- 6. our Python packages
pkg_files=()
for p in "${PY_PACKAGES[@]}"; do pkg_files+=("src/$p/setup.py" "src/$p/setup.cfg" "src/$p/package.xml"); done
pkg_hash="$(digest "${pkg_files[@]}")"
if ! fresh packages "$pkg_hash"; then
    log "installing ${PY_PACKAGES[*]} (editable)"
    args=()
    for p in "${PY_PACKAGES[@]}"; do args+=(-e "$ROOT/src/$p"); done
    mkdir -p "$ROOT/build"
    "${PIP[@]}" install --no-deps --no-build-isolation "${args[@]}" >"$ROOT/build/pip-editable.log" 2>&1 \
        || { tail -30 "$ROOT/build/pip-editable.log"; die "editable install failed (log: build/pip-editable.log)"; }
    stamp packages "$pkg_hash"
fi

# A cheap end-to-end check that the pieces meet.
"$VENV/bin/python" -c 'import rclpy, contact_interfaces.msg, contact_common, control_msgs.action' \
    || die "the venv does not import rclpy + contact_interfaces + control_msgs; delete .venv and run make setup again"
log "ready: . ./env.sh"
