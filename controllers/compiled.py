"""A controller exported to C (``heli-mj export``) and run back in heli-mj's loops: ``--controller c:DIR``.

``DIR`` holds ``heli_ctrl.h`` and ``heli_ctrl.c`` (as :mod:`heli_mj.apps.export`
writes them, or edited). :func:`controller_class` gives the
:class:`~heli_mj.controllers.base.Controller` subclass for ``DIR``; building
one compiles ``DIR/heli_ctrl.c`` with the system's C compiler (``$CC``, else
``cc``, ``gcc`` or ``clang``) and the flags of
:data:`heli_mj.controllers.compiled.STRICT_FLAGS`, together with a small batch wrapper
(:data:`BATCH_C`: one call steps N environments), into a shared library kept
in the cache (:func:`heli_mj.controllers.fuzzy.cache_dir` ``/c``, never the
working directory), named by the SHA-256 of the sources, the compiler and
the flags, and written atomically (a concurrent build of the same sources
writes the same file). It is loaded with ctypes; each tick steps every
environment's ``heli_ctrl_state`` through ``heli_ctrl_step``. So the code
that goes onto the rig is the code ``heli-mj check`` holds to account.

The gains, control period and voltage limits are compiled in: the scenario
must have the period and limits the C was exported for (else one line), and
``--gains`` is refused. The law's internal signals are not visible through
the C interface: a run records none.

The interface has a version, :data:`ABI`: the header defines it
(``HELI_CTRL_ABI``) and a stamp of its export (``HELI_CTRL_EXPORT``), which
``heli_ctrl.c`` checks with ``#error``, and the library answers it
(``heli_ctrl_abi()``). A folder of C another heli-mj exported (no stamp, or
another version), a header of one export beside the source of another, or a
library without a function heli-mj calls is one line saying to export again,
before anything runs.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Sequence

import numpy as np

from heli_mj.controllers.base import Controller, Gains
from heli_mj.errors import GainError, InputError, MissingDependency, MissingFileError
from heli_mj.io import path_argument
from heli_mj.model.mjcf import nominal_params
from heli_mj.model.params import HeliParams, RigParams, v_max

PREFIX = "c:"
"""``--controller c:DIR``: the exported C in folder DIR."""

BATCH_C = r"""/* heli-mj's batch wrapper around an exported controller (compiled with it; not part of the export) */
#include <stddef.h>

#include "heli_ctrl.h"

void heli_ctrl_batch_reset(size_t n, heli_ctrl_state *s)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        heli_ctrl_reset(&s[i]);
    }
}

/* n environments: q, q_dot, volts (n x 2) row-major; the references (n x 2), or (1 x 2) shared: ref_stride 0 */
void heli_ctrl_batch_step(size_t n, heli_ctrl_state *s, double t, const double *q, const double *q_dot,
                          const double *q_d, const double *q_d_dot, const double *q_d_ddot, size_t ref_stride,
                          double *volts)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        heli_ctrl_step(&s[i], t, q + 2 * i, q_dot + 2 * i, q_d + ref_stride * i, q_d_dot + ref_stride * i,
                       q_d_ddot + ref_stride * i, volts + 2 * i);
    }
}

/* one environment through n_ticks recorded ticks: x (n_ticks x 4) = [theta, theta_dot, phi, phi_dot] */
void heli_ctrl_replay(size_t n_ticks, heli_ctrl_state *s, const double *t, const double *x, const double *q_d,
                      const double *q_d_dot, const double *q_d_ddot, double *volts)
{
    size_t k;
    for (k = 0; k < n_ticks; ++k) {
        const double q[2] = {x[4 * k], x[4 * k + 2]};
        const double q_dot[2] = {x[4 * k + 1], x[4 * k + 3]};
        heli_ctrl_step(s, t[k], q, q_dot, q_d + 2 * k, q_d_dot + 2 * k, q_d_ddot + 2 * k, volts + 2 * k);
    }
}
"""

HEADER, SOURCE = "heli_ctrl.h", "heli_ctrl.c"
"""The exported C's two files (``heli-mj export`` writes them, ``--controller c:DIR`` compiles them)."""
STRICT_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic")
"""The flags the exported C compiles cleanly with (and that ``--controller c:DIR`` compiles it with)."""

ABI = 1
"""The version of the interface between heli-mj and an exported controller (``HELI_CTRL_ABI`` in the header,
``heli_ctrl_abi()`` in the library): C of another version is refused in one line (export it again)."""
FUNCTIONS = ("heli_ctrl_abi", "heli_ctrl_period", "heli_ctrl_state_size", "heli_ctrl_limits", "heli_ctrl_batch_reset",
             "heli_ctrl_batch_step", "heli_ctrl_replay")  # fmt: skip
"""What heli-mj calls in a compiled folder's library (the last three are :data:`BATCH_C`'s)."""
_ABI_LINE = re.compile(r"^[ \t]*#[ \t]*define[ \t]+HELI_CTRL_ABI[ \t]+(\S+)", re.M)
_EXPORT_LINE = re.compile(r"^[ \t]*#[ \t]*define[ \t]+HELI_CTRL_EXPORT[ \t]+(0x[0-9a-fA-F]+)UL\b", re.M)
_EXPORT_CHECK = re.compile(r"HELI_CTRL_EXPORT[ \t]*!=[ \t]*(0x[0-9a-fA-F]+)UL\b")


def compiler() -> list[str]:
    """The C compiler command: ``$CC`` (split like a shell), else the first of ``cc``, ``gcc``, ``clang`` found."""
    env = os.environ.get("CC", "").strip()
    if env:
        try:
            cmd = shlex.split(env)
        except ValueError as exc:  # an unbalanced quote, a trailing backslash
            raise InputError(
                f"CC={env!r}: cannot be split into a command as a shell would ({exc}); set CC to a compiler "
                "command such as gcc or 'ccache gcc', quotes balanced, or unset it"
            ) from None
        if not cmd:
            raise InputError(f"CC={env!r}: names no command; set CC to a compiler command such as gcc, or unset it")
        if shutil.which(cmd[0]) is None:
            raise MissingDependency(f"CC={env!r}: {cmd[0]} not found; set CC to a C compiler or unset it")
        return cmd
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    raise MissingDependency("no C compiler found (cc, gcc or clang, or $CC): --controller c:DIR compiles DIR with one")


@functools.lru_cache(maxsize=8)
def _compiler_id(cmd: tuple[str, ...]) -> str:
    try:
        out = subprocess.run([*cmd, "--version"], capture_output=True, text=True, timeout=60)
        return out.stdout.splitlines()[0] if out.stdout else " ".join(cmd)
    except (OSError, subprocess.SubprocessError):
        return " ".join(cmd)


def sources(folder: Path) -> tuple[Path, Path]:
    """``folder``'s ``heli_ctrl.c`` and ``heli_ctrl.h``, or one line naming what is missing."""
    folder = path_argument(folder, "controller c:DIR")
    if not folder.is_dir():
        raise MissingFileError(f"controller c:{folder}: no such folder (write one with heli-mj export --out)")
    missing = [n for n in (SOURCE, HEADER) if not (folder / n).is_file()]
    if missing:
        raise MissingFileError(f"controller c:{folder}: {' and '.join(missing)} missing (heli-mj export writes them)")
    return folder / SOURCE, folder / HEADER


def check_version(folder: Path, source: str, header: str) -> None:
    """One line if the C in ``folder`` (the texts of its source and header) is not of this heli-mj's interface
    (:data:`ABI`), or its header and source come from two exports."""
    again = f"export the controller again with this heli-mj (heli-mj export … --out {folder})"
    found = _ABI_LINE.search(header)
    if found is None:
        raise InputError(
            f"controller c:{folder}: {HEADER} has no HELI_CTRL_ABI, so it comes from an older heli-mj export "
            f"(this heli-mj reads interface {ABI}); {again}"
        )
    if found.group(1) != str(ABI):
        raise InputError(
            f"controller c:{folder}: {HEADER} is of interface {found.group(1)}, this heli-mj reads interface {ABI}; "
            f"{again}"
        )
    stamp, check = _EXPORT_LINE.search(header), _EXPORT_CHECK.search(source)
    if (stamp is None) != (check is None) or (stamp and check and int(stamp.group(1), 16) != int(check.group(1), 16)):
        raise InputError(
            f"controller c:{folder}: {HEADER} and {SOURCE} come from two different exports (HELI_CTRL_EXPORT "
            f"{stamp.group(1) if stamp else 'missing'} in {HEADER}, {check.group(1) if check else 'unchecked'} in "
            f"{SOURCE}); {again}"
        )


def _diagnostic(done: subprocess.CompletedProcess, cmd: list[str]) -> str:
    """The compiler's first error line, else its first line, else what it did (one line)."""
    lines = [ln.strip() for ln in f"{done.stderr or ''}\n{done.stdout or ''}".splitlines() if ln.strip()]
    errors = [ln for ln in lines if re.search(r"\berror\b", ln, re.I) and "ld returned" not in ln]
    first = (errors or [ln for ln in lines if "undefined reference" in ln] or lines or [""])[0]
    if not first:
        return f"{shlex.join(cmd)} exited with status {done.returncode} and printed nothing"
    return first if len(first) <= 300 else first[:297] + "…"


def build(folder: str | os.PathLike, extra_flags: Sequence[str] = ()) -> Path:
    """Compile ``folder``'s exported C with :data:`BATCH_C` into the cache; the shared library's path.

    ``extra_flags`` come after :data:`STRICT_FLAGS` (a later flag overrides an earlier one):
    for studies of other builds (``benchmarks/export_c.py``), never in heli-mj's loops.

    Raises:
      MissingDependency: no C compiler, or one that cannot be run.
      MissingFileError: no such folder, or no ``heli_ctrl.c`` / ``heli_ctrl.h`` in it.
      InputError: C of another heli-mj (:func:`check_version`), C that does not compile (the compiler's first
        error line), a ``$CC`` that cannot be parsed or makes no library, a cache that cannot be written.
    """
    from heli_mj.controllers.fuzzy import cache_dir

    if isinstance(extra_flags, (str, bytes)) or not all(isinstance(f, str) for f in extra_flags):
        raise InputError(f"extra_flags must be a sequence of str (compiler flags), got {extra_flags!r:.80}")
    folder = path_argument(folder, "controller c:DIR").resolve()
    src, hdr = sources(folder)
    try:
        src_bytes, hdr_bytes = src.read_bytes(), hdr.read_bytes()
    except OSError as exc:
        raise InputError(f"controller c:{folder}: cannot read {exc.filename}: {exc.strerror}") from None
    check_version(folder, src_bytes.decode("utf-8", "replace"), hdr_bytes.decode("utf-8", "replace"))
    cmd = compiler()
    flags = [*STRICT_FLAGS, *extra_flags, "-fPIC", "-shared"]
    digest = hashlib.sha256()
    compiler_id = _compiler_id(tuple(cmd))
    parts = (src_bytes, hdr_bytes, BATCH_C.encode(), compiler_id.encode(), " ".join(flags).encode())
    for part in parts:
        digest.update(hashlib.sha256(part).digest())
    root = cache_dir() / "c"
    lib = root / f"heli_ctrl_{digest.hexdigest()[:32]}.so"
    if lib.is_file():
        return lib
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp_dir = tempfile.TemporaryDirectory(dir=root, prefix=".build.")
    except OSError as exc:
        raise InputError(
            f"controller c:{folder}: cannot write the compiled library in {root} ({exc.strerror}); set HELI_MJ_CACHE "
            "to a folder heli-mj may write"
        ) from None
    with tmp_dir as tmp:
        batch = Path(tmp) / "heli_ctrl_batch.c"
        batch.write_text(BATCH_C)
        out = Path(tmp) / "lib.so"
        try:
            done = subprocess.run(
                [*cmd, *flags, "-I", str(folder), "-o", str(out), str(src), str(batch), "-lm"],
                capture_output=True, text=True, errors="replace", timeout=600,
            )  # fmt: skip
        except subprocess.TimeoutExpired:
            raise InputError(f"controller c:{folder}: the C compiler did not finish in 600 s") from None
        except OSError as exc:  # found but not runnable: not executable, not a program
            raise MissingDependency(
                f"controller c:{folder}: cannot run the C compiler {cmd[0]} ({exc.strerror}); set CC to a C compiler"
            ) from None
        if done.returncode != 0:
            raise InputError(f"controller c:{folder}: {SOURCE} does not compile: {_diagnostic(done, cmd)}")
        if not out.is_file():
            raise InputError(
                f"controller c:{folder}: {shlex.join(cmd)} exited 0 but wrote no library: is it a C compiler? Set CC "
                "to one"
            )
        os.replace(out, lib)
    return lib


@dataclass(frozen=True)
class CompiledGains(Gains):
    """An exported controller's gains are compiled into its C: the record has no fields."""

    @classmethod
    def load(cls, path) -> "CompiledGains":
        raise GainError(
            f"--gains {path}: an exported controller has its gains compiled into heli_ctrl.c; export again with --gains"
        )


class _Library:
    """The loaded shared library of one folder and its functions' signatures."""

    def __init__(self, path: Path) -> None:
        again = "export the controller again with this heli-mj"
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as exc:  # an undefined symbol: the source calls a function nothing defines
            raise InputError(f"compiled controller {path.name} does not load ({exc}); {again}") from None
        missing = [name for name in FUNCTIONS if not hasattr(lib, name)]
        if missing:
            raise InputError(
                f"compiled controller {path.name} has no {', '.join(missing)}: its C is not of this heli-mj's "
                f"interface {ABI}; {again}"
            )
        vp, sz, dbl = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double
        lib.heli_ctrl_abi.restype = ctypes.c_int
        lib.heli_ctrl_abi.argtypes = []
        if lib.heli_ctrl_abi() != ABI:
            raise InputError(
                f"compiled controller {path.name} is of interface {lib.heli_ctrl_abi()}, this heli-mj's is {ABI}; "
                f"{again}"
            )
        lib.heli_ctrl_period.restype = dbl
        lib.heli_ctrl_period.argtypes = []
        lib.heli_ctrl_state_size.restype = sz
        lib.heli_ctrl_state_size.argtypes = []
        lib.heli_ctrl_limits.restype = None
        lib.heli_ctrl_limits.argtypes = [vp]
        lib.heli_ctrl_batch_reset.restype = None
        lib.heli_ctrl_batch_reset.argtypes = [sz, vp]
        lib.heli_ctrl_batch_step.restype = None
        lib.heli_ctrl_batch_step.argtypes = [sz, vp, dbl, vp, vp, vp, vp, vp, sz, vp]
        lib.heli_ctrl_replay.restype = None
        lib.heli_ctrl_replay.argtypes = [sz, vp, vp, vp, vp, vp, vp, vp]
        self.lib = lib
        self.path = path
        self.period = float(lib.heli_ctrl_period())
        limits = np.zeros(2)
        lib.heli_ctrl_limits(limits.ctypes.data)
        self.v_max = limits
        self.state_size = int(lib.heli_ctrl_state_size())


@functools.lru_cache(maxsize=32)
def _load(path: Path) -> _Library:
    return _Library(path)


class CompiledController(Controller):
    """The law compiled from an exported folder (``--controller c:DIR``), stepped through ctypes.

    Subclassed per folder by :func:`controller_class` (class attribute ``folder``).
    """

    name: ClassVar[str] = PREFIX
    Gains = CompiledGains
    folder: ClassVar[Path] = Path()
    extra_flags: ClassVar[tuple[str, ...]] = ()  # build()'s: for studies of other builds, never set by heli-mj

    def __init__(self, gains=None, *, nominal=None, dt: float | None = None, **options) -> None:
        label = f"{PREFIX}{self.folder}"
        if gains is not None and not isinstance(gains, CompiledGains) and gains != [CompiledGains()]:
            raise GainError(
                f"controller {label} has its gains compiled into heli_ctrl.c and takes none; export again with "
                "--gains to change them"
            )
        if options:
            raise GainError(f"controller {label} takes no options ({', '.join(sorted(options))}): they are compiled in")
        if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating))
                               or not 0 < float(dt) < float("inf")):  # fmt: skip
            raise InputError(f"controller {label}: dt must be a finite number of seconds > 0, got {dt!r:.40}")
        if nominal is not None and not isinstance(nominal, (HeliParams, RigParams)):
            raise InputError(
                f"controller {label}: nominal must be a HeliParams or RigParams record, got {type(nominal).__name__}"
            )
        lib = _load(build(self.folder, self.extra_flags))
        if dt is not None and abs(float(dt) - lib.period) > 1e-12:
            raise InputError(
                f"controller {label} was exported for a control period of {lib.period:g} s, the scenario's is "
                f"{float(dt):g} s; export it with that scenario (heli-mj export --scenario …)"
            )
        if nominal is not None and not np.array_equal(v_max(nominal), lib.v_max):
            raise InputError(
                f"controller {label} clamps to ±{lib.v_max.tolist()} V, the scenario's limits are "
                f"±{v_max(nominal).tolist()} V; export it with that scenario (heli-mj export --scenario …)"
            )
        if nominal is None:  # the MJCF's model, with the limits the C clamps to
            nominal = dataclasses.replace(nominal_params(), Vp_max=float(lib.v_max[0]), Vy_max=float(lib.v_max[1]))
        super().__init__(CompiledGains(), nominal=nominal, dt=lib.period)
        self._lib = lib
        self._states = np.zeros((1, -(-lib.state_size // 8)))

    @classmethod
    def default_gains(cls) -> CompiledGains:
        return CompiledGains()

    def _reset_state(self) -> None:
        words = -(-self._lib.state_size // 8)  # the state holds doubles: float64 rows keep it aligned
        self._states = np.zeros((self.n, words))
        self._lib.lib.heli_ctrl_batch_reset(self.n, self._states.ctypes.data)

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out) -> None:
        q, q_dot = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(q_dot, dtype=float)
        refs = [np.ascontiguousarray(r, dtype=float) for r in (q_d, q_d_dot, q_d_ddot)]
        stride = 0 if refs[0].shape[0] == 1 else 2
        target = out if out.flags.c_contiguous else np.empty((self.n, 2))
        self._lib.lib.heli_ctrl_batch_step(
            self.n, self._states.ctypes.data, float(t), q.ctypes.data, q_dot.ctypes.data, refs[0].ctypes.data,
            refs[1].ctypes.data, refs[2].ctypes.data, stride, target.ctypes.data,
        )  # fmt: skip
        if target is not out:
            out[:] = target

    def replay(self, t, state, q_d, q_d_dot, q_d_ddot) -> np.ndarray:
        """:func:`replay` through this controller's library."""
        return replay(self._lib.path, t, state, q_d, q_d_dot, q_d_ddot)


def replay(library: str | os.PathLike, t, state, q_d, q_d_dot, q_d_ddot) -> np.ndarray:
    """One environment from the start of a run through recorded ticks, in the compiled ``library`` (:func:`build`).

    ``state`` ``(T, 4)`` ``[θ, θ̇, φ, φ̇]`` (rad, rad/s), the references ``(T, 2)``, times ``(T,)`` s;
    returns the volts ``(T, 2)``.
    """
    lib = _load(path_argument(library, "library"))
    try:
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (t, state, q_d, q_d_dot, q_d_ddot)]
    except (TypeError, ValueError, OverflowError):
        raise InputError("replay takes numbers: t (T,), state (T, 4) and references (T, 2)") from None
    n_t = arrays[0].shape[0] if arrays[0].ndim else -1
    if arrays[0].ndim != 1 or arrays[1].shape != (n_t, 4) or any(a.shape != (n_t, 2) for a in arrays[2:]):
        raise InputError("replay takes t (T,), state (T, 4) and references (T, 2)")
    s = np.zeros((1, -(-lib.state_size // 8)))
    lib.lib.heli_ctrl_batch_reset(1, s.ctypes.data)
    volts = np.empty((n_t, 2))
    lib.lib.heli_ctrl_replay(n_t, s.ctypes.data, *(a.ctypes.data for a in arrays), volts.ctypes.data)
    return volts


@functools.lru_cache(maxsize=32)
def _class_for(folder: Path) -> type[CompiledController]:
    return type(
        "CompiledController",
        (CompiledController,),
        {"name": f"{PREFIX}{folder}", "folder": folder, "__module__": __name__},
    )


def controller_class(spec: str) -> type[CompiledController]:
    """The controller class of ``c:DIR`` (one per folder); the folder must hold ``heli_ctrl.c`` and ``.h``."""
    if isinstance(spec, os.PathLike):
        spec = os.fspath(spec)
    if not isinstance(spec, str):
        raise InputError(f"controller c:DIR must be a str (c: and a folder), got {type(spec).__name__}")
    text = spec[len(PREFIX) :] if spec.startswith(PREFIX) else spec
    if not text.strip():
        raise GainError("controller c:DIR needs a folder, e.g. c:exported (written by heli-mj export --out)")
    folder = path_argument(text, "controller c:DIR").expanduser()
    sources(folder)
    cls = _class_for(folder.resolve())
    cls.name = f"{PREFIX}{text}"  # as the user wrote it: the run's label
    return cls
