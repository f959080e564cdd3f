"""pybullet's OpenGL renderer through EGL: headless, on a GPU or on Mesa's llvmpipe.

pybullet ships an EGL plugin (the ``eglRenderer`` extension in its wheel).  Loaded into a
``DIRECT`` client *before* any body is created, it lets ``getCameraImage`` render with
``ER_BULLET_HARDWARE_OPENGL``; without a GPU, EGL runs on llvmpipe, Mesa's multi-threaded
software rasteriser (Debian: ``libegl1``, ``libegl-mesa0``, ``libgl1-mesa-dri``).

Things the plugin does not let a caller choose, handled here:

- When EGL cannot start (no ``libEGL``, no EGL device), the plugin calls ``exit()``: a process
  that tries it may die.  Callers that must survive try it in a separate process
  (:mod:`sim_bridge.core.render_worker` does).  Its chatter on stdout goes to ``log_path``.
- Every frame it first renders a shadow map (a fixed cost of ~45 ms per frame on llvmpipe, the
  larger part of a 640x480 frame), although TinyRenderer draws no shadows by default.  The
  switch is a global of the plugin's renderer (``useShadowMap``) with no API; :func:`connect`
  finds it in the plugin's ELF symbol table and turns it off, after checking that the symbol is
  the one-byte, writable flag it expects.  A differently built plugin keeps its shadows (slower,
  and the colour differs more), never a wrong write.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os
import re
import struct
import sys
from dataclasses import dataclass
from pathlib import Path

PLUGIN_ENTRY = "_eglRendererPlugin"

# llvmpipe's rasteriser threads (LP_NUM_THREADS) when the environment does not set them: all
# cores but one, at most 4, so that the physics loop and the DDS threads of the node that owns
# the world keep a core (the render worker's own thread feeds llvmpipe too).
MAX_DEFAULT_THREADS = 4


class EglUnavailable(RuntimeError):
    """EGL (or pybullet's plugin for it) cannot start here."""


@dataclass(frozen=True)
class GlInfo:
    vendor: str
    renderer: str
    version: str
    threads: str  # LP_NUM_THREADS as it was when the context was made ("" = llvmpipe's own choice)
    shadows: bool  # the plugin still renders its shadow map
    depth_bits: int  # of the depth buffer the plugin renders into (16 where EGL would not say)

    def describe(self) -> str:
        what = f"OpenGL {self.version or '?'} through EGL on {self.renderer or '?'}, {self.depth_bits}-bit depth"
        if "llvmpipe" in self.renderer.lower() and self.threads:
            what += f", LP_NUM_THREADS={self.threads}"
        return what + (", shadow pass on" if self.shadows else "")


def plugin_path() -> str:
    """File of pybullet's EGL plugin; :class:`EglUnavailable` when the wheel has none."""
    spec = importlib.util.find_spec("eglRenderer")
    if spec is None or not spec.origin:
        raise EglUnavailable("pybullet's eglRenderer plugin is not installed")
    return spec.origin


def default_llvmpipe_threads(cpus: int | None = None) -> int:
    cpus = cpus or os.cpu_count() or 1
    return max(1, min(cpus - 1, MAX_DEFAULT_THREADS))


@contextlib.contextmanager
def redirect_stdio(path: str | os.PathLike | None):
    """Point the C-level stdout and stderr (fds 1, 2) at ``path`` (appended) meanwhile; None = keep."""
    if path is None:
        yield
        return
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    libc.fflush(None)
    saved = [os.dup(1), os.dup(2)]
    target = os.open(os.fspath(path), os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.dup2(target, 1)
        os.dup2(target, 2)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, target):
            os.close(fd)


def connect(log_path: str | os.PathLike | None = None) -> tuple[int, GlInfo]:
    """A new pybullet ``DIRECT`` client with the EGL plugin loaded → (client id, what renders).

    Sets ``LP_NUM_THREADS`` to :func:`default_llvmpipe_threads` unless the environment has it.
    Raises :class:`EglUnavailable` when the plugin does not load; the process may also exit
    (the plugin's own way of failing), with its reason in ``log_path``.
    """
    import pybullet as p

    path = plugin_path()
    os.environ.setdefault("LP_NUM_THREADS", str(default_llvmpipe_threads()))
    # The plugin takes EGL's first config, on Mesa one with a 10-bit colour buffer; reading 8-bit pixels
    # back from it converts each one (~7 % of a frame).  Mesa's driconf option hides such configs.
    os.environ.setdefault("allow_rgb10_configs", "false")
    start = _size(log_path)
    client = p.connect(p.DIRECT)
    with redirect_stdio(log_path):
        plugin = p.loadPlugin(path, PLUGIN_ENTRY, physicsClientId=client)
    if plugin < 0:
        p.disconnect(client)
        raise EglUnavailable(f"pybullet could not load its EGL plugin ({path})")
    shadows = not disable_shadow_map(path)
    depth_bits = current_depth_bits() or 16
    text = _read_from(log_path, start)
    info = GlInfo(
        vendor=_field(text, "GL_VENDOR"),
        renderer=_field(text, "GL_RENDERER"),
        version=_field(text, "GL_VERSION"),
        threads=os.environ.get("LP_NUM_THREADS", ""),
        shadows=shadows,
        depth_bits=depth_bits,
    )
    return client, info


def current_depth_bits() -> int | None:
    """Depth-buffer bits of this thread's current EGL context (the plugin's, after it loaded); None: unknown.

    The plugin asks EGL for at least 8 bits and takes the first config; Mesa lists 16 bits first.
    """
    egl_config_id, egl_depth_size, egl_none = 0x3028, 0x3025, 0x3038
    try:
        lib = ctypes.CDLL("libEGL.so.1")
        lib.eglGetCurrentDisplay.restype = lib.eglGetCurrentContext.restype = ctypes.c_void_p
        lib.eglQueryContext.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_int)]
        lib.eglChooseConfig.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
        lib.eglChooseConfig.argtypes += [ctypes.c_int, ctypes.POINTER(ctypes.c_int)]
        lib.eglGetConfigAttrib.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_int)]
    except (OSError, AttributeError):
        return None
    display, context = lib.eglGetCurrentDisplay(), lib.eglGetCurrentContext()
    config_id, config, count, bits = ctypes.c_int(), ctypes.c_void_p(), ctypes.c_int(), ctypes.c_int()
    if not (display and context and lib.eglQueryContext(display, context, egl_config_id, ctypes.byref(config_id))):
        return None
    attributes = (ctypes.c_int * 3)(egl_config_id, config_id.value, egl_none)
    if not lib.eglChooseConfig(display, attributes, ctypes.byref(config), 1, ctypes.byref(count)) or count.value < 1:
        return None
    if not lib.eglGetConfigAttrib(display, config, egl_depth_size, ctypes.byref(bits)) or bits.value <= 0:
        return None
    return bits.value


def _size(path) -> int:
    try:
        return os.path.getsize(path) if path is not None else 0
    except OSError:
        return 0


def _read_from(path, offset: int) -> str:
    if path is None:
        return ""
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            return f.read().decode(errors="replace")
    except OSError:
        return ""


def _field(text: str, key: str) -> str:
    match = re.search(rf"^{key}=(.*)$", text, re.MULTILINE)
    return match.group(1).strip() if match else ""


# ---------------------------------------------------------------------- the shadow-map switch

_SHADOW_FLAG = "useShadowMap"
_ANCHOR = "PyInit_eglRenderer"  # exported, so ctypes can say where the library was loaded


def disable_shadow_map(path: str) -> bool:
    """Turn the loaded plugin's shadow pass off → whether it is off (see the module docstring)."""
    try:
        symbols = elf_symbols(Path(path).read_bytes(), {_SHADOW_FLAG, _ANCHOR})
    except (OSError, ValueError, struct.error):
        return False
    flag, anchor = symbols.get(_SHADOW_FLAG), symbols.get(_ANCHOR)
    if flag is None or anchor is None or flag.size != 1 or not flag.writable or flag.kind != _STT_OBJECT:
        return False
    try:
        lib = ctypes.CDLL(path)  # the same, already loaded library: dlopen counts references
        loaded = ctypes.cast(getattr(lib, _ANCHOR), ctypes.c_void_p).value
    except (OSError, AttributeError):
        return False
    if not loaded:
        return False
    byte = ctypes.c_uint8.from_address(loaded - anchor.value + flag.value)
    if byte.value not in (0, 1):
        return False  # not a bool: leave it alone
    byte.value = 0
    return True


_STT_OBJECT = 1
_SHT_SYMTAB, _SHT_DYNSYM = 2, 11
_SHF_WRITE = 0x1


@dataclass(frozen=True)
class ElfSymbol:
    value: int  # address relative to the load base
    size: int
    kind: int  # STT_*
    writable: bool  # defined in a writable section


def elf_symbols(image: bytes, names: set[str]) -> dict[str, ElfSymbol]:
    """The named, defined symbols of a little-endian ELF64 file (from its ``.symtab`` and ``.dynsym``)."""
    import numpy as np

    if image[:4] != b"\x7fELF" or image[4] != 2 or image[5] != 1:
        raise ValueError("not a little-endian ELF64 file")
    (shoff,) = struct.unpack_from("<Q", image, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", image, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", image, shoff + i * shentsize) for i in range(shnum)]
    entry = np.dtype(
        [("name", "<u4"), ("info", "u1"), ("other", "u1"), ("shndx", "<u2"), ("value", "<u8"), ("size", "<u8")]
    )
    found: dict[str, ElfSymbol] = {}
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind not in (_SHT_SYMTAB, _SHT_DYNSYM) or entsize != entry.itemsize:
            continue
        strings = image[sections[link][4] : sections[link][4] + sections[link][5]]
        table = np.frombuffer(image, entry, count=size // entsize, offset=offset)
        for name in names - found.keys():
            key, starts, at = name.encode() + b"\0", [], -1
            while (at := strings.find(key, at + 1)) >= 0:  # a name may also end a longer string
                starts.append(at)
            rows = table[np.isin(table["name"], starts) & (table["shndx"] > 0) & (table["shndx"] < len(sections))]
            if len(rows):
                sym = rows[0]
                writable = bool(sections[int(sym["shndx"])][2] & _SHF_WRITE)
                found[name] = ElfSymbol(int(sym["value"]), int(sym["size"]), int(sym["info"]) & 0xF, writable)
    return found
