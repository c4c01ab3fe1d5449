"""``heli-mj export``: a built-in controller as C99 for the rig's own processor.

:func:`generate` writes one controller, as the project builds it for a
scenario, into three C files: ``heli_ctrl.h`` (the interface, the same for
every controller), ``heli_ctrl.c`` (the law, its gains, voltage limits,
control period, nominal model and fuzzy table as constants) and
``example_main.c`` (a microcontroller's main loop behind three stubs).

Every constant comes from the controller object itself, through
:meth:`~heli_mj.controllers.base.Controller.law`: the arrays its compiled
law takes (gains per axis, the nominal model vector of
:func:`~heli_mj.controllers.base.nominal_vector`, the tabulated fuzzy
systems, the PID's inverse input matrix, the LQR's feedback matrix). Nothing
is derived again here, so whatever nominal model a controller holds is what
the C holds. Numbers are written as C99 hexadecimal floating constants
(``0x1.8p+1``): exact, bit for bit. The C functions do the floating-point
operations of the numba functions (``sliding_mode_env``, ``pid_env``,
``lqr_env``, ``fuzzy_pd_env``, ``inverse_dynamics_cs``, ``interp_table``,
``bilinear``) in the same order, so compiled without contraction into fused
multiply-adds (``-ffp-contract=off``) they give the same volts bit for bit
(``tests/test_export.py``; ``docs/export.md`` says what is and is not).

The C uses only ``<math.h>`` (``sin``, ``cos``, ``sqrt``, ``fabs``,
``copysign``), ``<stddef.h>`` and ``<string.h>``; it allocates nothing and
its only file-scope objects are ``static const``. The header carries the
interface version (``HELI_CTRL_ABI``, :data:`heli_mj.controllers.compiled.ABI`)
and a stamp of the export (``HELI_CTRL_EXPORT``, a digest of the two files),
which the source checks, so a header beside another export's source does not
compile and ``--controller c:DIR`` refuses it in one line.

:func:`export` and :func:`write` treat the output folder as a result folder
(:func:`heli_mj.io.result_folder`): a folder holding anything but an earlier
export is refused before any work, and the three files are written into a
folder beside it that then takes its place, so the folder always holds one
export whole, or the earlier one (``kill -9`` included).

This module registers the subcommand (:func:`add_parser`): at its top only
the standard library and :mod:`heli_mj.errors`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from heli_mj.controllers.compiled import ABI, HEADER, SOURCE, STRICT_FLAGS  # noqa: F401  (re-exported)
from heli_mj.errors import GainError, InputError
from heli_mj.io import path_argument

EXAMPLE = "example_main.c"
FILES = (HEADER, SOURCE, EXAMPLE)
"""What :func:`write` puts in the output folder."""

ALLOWED_HEADERS = ("math.h", "stddef.h", "stdint.h", "string.h")
"""The standard headers the exported C may include (besides its own ``heli_ctrl.h``)."""

NOMINAL_LAYOUT = ("M00", "JY", "ML2", "MGL", "BP", "BY", "KPP", "KPY", "KYP", "KYY", "PROJ", "VP", "VY", "MGZ", "QSC",
                  "Q2", "ISC", "ISS", "SQP", "SQY", "GP", "GY", "LINP", "LINY")  # fmt: skip
"""The nominal-model vector (``heli_mj.controllers.base`` ``NOM_*``, in order) that :data:`INVERSE_DYNAMICS`
holds the C of; a rig model whose controllers hold another vector adds its layout and C there."""


@dataclass(frozen=True)
class Provenance:
    """Where an exported controller comes from, for the comment at the top of each file.

    Attributes:
      version: heli-mj's version.
      controller: the controller's name.
      gains: the gains file, or '' for the controller's defaults; gains_sha256 its SHA-256.
      fis: the ``.fis`` (or JSON) files given with ``--fis`` and their SHA-256, as (path, sha256) pairs.
      fis_mode: the fuzzy evaluation mode.
      scenario: the scenario (preset name or file); scenario_sha256 the file's SHA-256 ('' for a preset).
      rig: the MJCF the nominal model comes from; rig_sha256 its SHA-256.
      controller_model: ``plant`` or ``shipped``.
    """

    version: str
    controller: str
    gains: str = ""
    gains_sha256: str = ""
    fis: tuple[tuple[str, str], ...] = ()
    fis_mode: str = "default"
    scenario: str = ""
    scenario_sha256: str = ""
    rig: str = ""
    rig_sha256: str = ""
    controller_model: str = "plant"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "fis":
                try:
                    pairs = tuple((p, h) for p, h in value)
                except (TypeError, ValueError):
                    pairs = None
                if pairs is None or not all(isinstance(x, str) for pair in pairs for x in pair):
                    raise InputError(f"Provenance.fis must be (path, sha256) pairs of str, got {value!r:.80}")
                object.__setattr__(self, "fis", pairs)
            elif not isinstance(value, str):
                raise InputError(f"Provenance.{f.name} must be a str, got {type(value).__name__}")

    def lines(self) -> list[str]:
        """The comment's lines."""
        out = [
            f"heli-mj {self.version}: controller {self.controller}",
            "gains: " + (f"{self.gains} (SHA-256 {self.gains_sha256})" if self.gains else "the controller's defaults"),
        ]
        if self.fis:
            out += [f"fuzzy system: {p} (SHA-256 {h})" for p, h in self.fis]
        out.append(f"fuzzy mode: {self.fis_mode}")
        scen = f"{self.scenario} (SHA-256 {self.scenario_sha256})" if self.scenario_sha256 else self.scenario
        out.append(f"scenario: {scen}")
        out.append(f"rig: {self.rig}, SHA-256 {self.rig_sha256}; controller model: {self.controller_model}")
        return out


def sha256_file(path: str | Path) -> str:
    """SHA-256 of a file's bytes (what ``sha256sum`` prints)."""
    p = path_argument(path, "file")
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise InputError(f"{p}: cannot read it ({exc.strerror})") from None


# ---------------------------------------------------------------- numbers
def c_double(x: float) -> str:
    """``x`` as an exact C99 constant: a hexadecimal floating constant, or ``INFINITY``."""
    try:
        x = float(x)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"a controller constant must be a number, got {x!r:.40}") from None
    if math.isnan(x):
        raise InputError("a controller constant is NaN: nothing to export")
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return x.hex()


def _array(name: str, values, comment: str, per_line: int = 4) -> str:
    flat = [c_double(v) for v in values]
    rows = [", ".join(flat[k : k + per_line]) for k in range(0, len(flat), per_line)]
    body = ",\n    ".join(rows)
    return f"/* {comment} */\nstatic const double {name}[{len(flat)}] = {{\n    {body}\n}};\n"


def _pair(name: str, values, comment: str) -> str:
    a, b = (float(v) for v in values)
    return f"static const double {name}[2] = {{{c_double(a)}, {c_double(b)}}}; /* {comment}: {a!r}, {b!r} */\n"


def _comment(lines: Sequence[str]) -> str:
    body = "\n".join(f" * {_comment_text(ln)}".rstrip() for ln in lines)
    return f"/*\n{body}\n */\n"


def _comment_text(text: str) -> str:
    """``text`` (a user's path, say) safe inside a C comment under the strict flags: ASCII, one line, no ``*/``
    to end it, no ``/*`` (``-Wcomment``), no ``??`` (a trigraph in C99); escaped, not dropped."""
    text = str(text).encode("ascii", "backslashreplace").decode("ascii")
    text = "".join(ch if ch.isprintable() else f"\\x{ord(ch):02x}" for ch in text)
    return re.sub(r"\?(?=\?)", r"?\\", text.replace("*/", "*\\/").replace("/*", "/\\*"))


# ------------------------------------------------------------- C pieces
_CLIP = """
/* v within +-lim (NaN stays NaN): heli_mj.model.analytic.clip_volts */
static double clip_volts(double v, double lim)
{
    return v < -lim ? -lim : (v > lim ? lim : v);
}
"""

_INVERSE_DYNAMICS = """
/* Volts giving accelerations (a0, a1) in the nominal model at cos/sin of the pitch c, s and the rates
 * (qd0, qd1): M(theta) qdd + h(q, qd) + B qd = G(theta) V solved with the 2x2 input matrix, a determinant
 * below 1e-9 held at +-1e-9; unclipped (heli_mj.controllers.base.inverse_dynamics_cs). */
static void inverse_dynamics(double c, double s, double qd0, double qd1, double a0, double a1, double v[2])
{
    const double ml2 = NOM[NOM_ML2];
    const double m11 = NOM[NOM_JY] + ml2 * (c * c) + NOM[NOM_ISC] * (s * c) + NOM[NOM_ISS] * (s * s);
    const double q = NOM[NOM_QSC] * s * c + NOM[NOM_Q2] * (c * c - s * s);
    double tau0 = NOM[NOM_M00] * a0 + NOM[NOM_BP] * qd0;
    double tau1 = m11 * a1 + NOM[NOM_BY] * qd1;
    double g10 = NOM[NOM_KYP];
    double g11 = NOM[NOM_KYY];
    const double g00 = NOM[NOM_KPP];
    const double g01 = NOM[NOM_KPY];
    double det;
    tau0 = tau0 + ((NOM[NOM_MGL] * c - NOM[NOM_MGZ] * s) + q * (qd1 * qd1));
    tau1 = tau1 + -2.0 * q * qd0 * qd1;
    if (NOM[NOM_PROJ] != 0.0) {
        g10 = g10 * c;
        g11 = g11 * c;
    }
    det = g00 * g11 - g01 * g10;
    if (fabs(det) < 1e-9) {
        det = copysign(1e-9, det);
    }
    rotor_volts((g11 * tau0 - g01 * tau1) / det, (-g10 * tau0 + g00 * tau1) / det, v);
}
"""

_ROTOR_VOLTS = """
/* A signed-square rotor's volts for its force f: V = sign(f) sqrt(|f| / g), or with a linear term c
 * (f = g V (|V| + c)) V = sign(f) 2 x / (c + sqrt(c^2 + 4 x)), x = |f| / g. */
static double square_root_volts(double f, double g, double c)
{
    double x;
    if (c == 0.0) {
        return copysign(sqrt(fabs(f) / g), f);
    }
    x = fabs(f) / g;
    return copysign(2.0 * x / (c + sqrt(c * c + 4.0 * x)), f);
}

/* The volts giving rotor forces (f0, f1) in the nominal thrust maps: a linear rotor's force is its volts,
 * a signed-square rotor's as square_root_volts inverts it (heli_mj.controllers.base.rotor_volts). */
static void rotor_volts(double f0, double f1, double v[2])
{
    if (NOM[NOM_SQP] != 0.0) {
        f0 = square_root_volts(f0, NOM[NOM_GP], NOM[NOM_LINP]);
    }
    if (NOM[NOM_SQY] != 0.0) {
        f1 = square_root_volts(f1, NOM[NOM_GY], NOM[NOM_LINY]);
    }
    v[0] = f0;
    v[1] = f1;
}
"""

INVERSE_DYNAMICS = {NOMINAL_LAYOUT: _ROTOR_VOLTS + _INVERSE_DYNAMICS}
"""The C ``inverse_dynamics(c, s, qd0, qd1, a0, a1, v)`` per nominal-vector layout (its entries are ``NOM_*``)."""

_SIGN = """
/* np.sign: +-1, 0 at +-0, NaN at NaN */
static double sign_of(double x)
{
    if (x > 0.0) {
        return 1.0;
    }
    if (x < 0.0) {
        return -1.0;
    }
    if (x == 0.0) {
        return 0.0;
    }
    return x;
}
"""

_INTERP = """
/* np.interp(x, xp, fp) for one value on n increasing nodes (heli_mj.controllers.smc.interp_table) */
static double interp_table(double x, const double *xp, const double *fp, int n)
{
    int lo;
    double slope, r;
    if (x != x) {
        return x;
    }
    if (x < xp[0]) {
        return fp[0];
    }
    if (x >= xp[n - 1]) {
        return fp[n - 1];
    }
    lo = (int)((x - xp[0]) / ((xp[n - 1] - xp[0]) / (double)(n - 1)));
    if (lo > n - 2) {
        lo = n - 2;
    } else if (lo < 0) {
        lo = 0;
    }
    while (lo > 0 && xp[lo] > x) {
        lo -= 1;
    }
    while (lo < n - 2 && xp[lo + 1] <= x) {
        lo += 1;
    }
    if (x == xp[lo]) {
        return fp[lo];
    }
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo]);
    r = slope * (x - xp[lo]) + fp[lo];
    if (r != r) {
        r = slope * (x - xp[lo + 1]) + fp[lo + 1];
        if (r != r && fp[lo] == fp[lo + 1]) {
            r = fp[lo];
        }
    }
    return r;
}
"""

_INTERP_UNIFORM = """
/* node i of n uniform nodes x = [start, step, stop], as np.linspace computes it */
static double node_x(const double x[3], int i, int n)
{
    return i == n - 1 ? x[2] : (double)i * x[1] + x[0];
}
""" + re.sub(r"xp\[([^\]]+)\]", r"node_x(xp, \1, n)", _INTERP).replace(
    "on n increasing nodes", "on n uniform nodes xp = [start, step, stop]"
)

_BILINEAR = """
/* cell index and fraction of the table coordinate u (node units) on n nodes, held at the ends */
static int table_cell(double u, int n, double *frac)
{
    int i;
    if (u <= 0.0) {
        *frac = 0.0;
        return 0;
    }
    if (u >= (double)(n - 1)) {
        *frac = 1.0;
        return n - 2;
    }
    i = (int)u;
    if (i > n - 2) {
        i = n - 2;
    }
    *frac = u - (double)i;
    return i;
}

/* z (n x n, row-major) sampled at (x0 + i / x_scale, y0 + j / y_scale), interpolated bilinearly at (x, y),
 * the edge values held outside (heli_mj.controllers.fuzzy_pd.bilinear) */
static double bilinear(const double *z, int n, const double grid[4], double x, double y)
{
    const double u = (x - grid[0]) * grid[1];
    const double v = (y - grid[2]) * grid[3];
    double a, b, lo, hi;
    int i, j;
    if (u != u || v != v) {
        return u + v;
    }
    i = table_cell(u, n, &a);
    j = table_cell(v, n, &b);
    lo = z[i * n + j] + b * (z[i * n + j + 1] - z[i * n + j]);
    hi = z[(i + 1) * n + j] + b * (z[(i + 1) * n + j + 1] - z[(i + 1) * n + j]);
    return lo + a * (hi - lo);
}
"""

_API = """
size_t heli_ctrl_state_size(void)
{
    return sizeof(heli_ctrl_state);
}

void heli_ctrl_reset(heli_ctrl_state *s)
{
    memset(s, 0, sizeof *s);
}

double heli_ctrl_period(void)
{
    return CONTROL_PERIOD;
}

int heli_ctrl_abi(void)
{
    return HELI_CTRL_ABI;
}

void heli_ctrl_limits(double v_max[2])
{
    v_max[0] = NOM[NOM_VP];
    v_max[1] = NOM[NOM_VY];
}
"""

_STEP_SIGNATURE = """void heli_ctrl_step(heli_ctrl_state *s, double t, const double q[2], const double q_dot[2],
                    const double q_d[2], const double q_d_dot[2], const double q_d_ddot[2], double volts[2])"""


# --------------------------------------------------------------- families
def _sliding(ctrl, args) -> tuple[str, str, str]:
    """(state members, constants + helpers, step body) of a sliding-mode law."""
    import numpy as np

    from heli_mj.controllers import smc

    kind, C, H, P1, P2, width, _w, tx, ty, _f, _nom, dt = args
    names = {p: n for p, n in zip(("C", "H", "P1", "P2"), ctrl.pairs)}
    label = {k: (f"{a}, {b}" if a else "zero") for k, (a, b) in names.items()}
    consts = _pair("GAIN_C", C[0], f"surface slope, 1/s ({label['C']})")
    consts += _pair("GAIN_H", H[0], f"linear reaching gain, 1/s ({label['H']})")
    helpers = _SIGN if kind in (smc.SMC_SIGN, smc.SMC_SUPER_TWISTING) else ""
    uses_p2 = kind != smc.SMC_SIGN
    if kind != smc.SMC_FUZZY:
        consts += _pair("GAIN_P1", P1[0], f"switching gain ({label['P1']})")
    if uses_p2:
        consts += _pair("GAIN_P2", P2[0], f"switching gain ({label['P2']})")
    state = "    double unused; /* this law keeps no state between ticks */\n"
    fuzzy_args, fuzzy_params = "", ""
    if kind == smc.SMC_SIGN:
        switch = "    v = -GAIN_P1[a] * sign_of(s);\n"
    elif kind == smc.SMC_BOUNDARY:
        switch = (
            "    z = s / GAIN_P2[a];\n    if (z < -1.0) {\n        z = -1.0;\n    } else if (z > 1.0) {\n"
            "        z = 1.0;\n    }\n    v = -GAIN_P1[a] * z;\n"
        )
    elif kind == smc.SMC_SUPER_TWISTING:
        state = "    double w[2]; /* the super-twisting integrals, rad/s^2 (pitch, yaw) */\n"
        switch = (
            "    sgn = sign_of(s);\n    v = -GAIN_P1[a] * sqrt(fabs(s)) * sgn + w[a];\n"
            "    w[a] = w[a] - GAIN_P2[a] * sgn * CONTROL_PERIOD;\n"
        )
    else:
        n = tx.shape[1]
        consts += _pair("FUZZY_WIDTH", width, "normalisation width W of s, rad/s")
        consts += f"#define FUZZY_POINTS {n}\n"
        # inputs on a uniform grid (np.linspace: node i is i * step + start, the last one stop, bit for bit)
        # are written as their three numbers and computed, which halves the tables
        uniform = all(_linspace(tx[a]) is not None for a in range(2))
        tables = {}
        for a, axis in enumerate(("PITCH", "YAW")):
            for kind_name, arr in (("X", tx[a]), ("Y", ty[a])):
                if kind_name == "X" and uniform:
                    arr = np.array(_linspace(arr))
                same = tables.get((kind_name, "PITCH"))
                if a == 1 and same is not None and same[1].tobytes() == arr.tobytes():
                    tables[(kind_name, axis)] = same
                    continue
                tables[(kind_name, axis)] = (f"FUZZY_{kind_name}_{axis}", arr)
                if kind_name == "X" and uniform:
                    what = "input nodes s/W: [start, step, stop], node i = i * step + start, the last stop"
                else:
                    what = "inputs s/W" if kind_name == "X" else "outputs f"
                consts += _array(f"FUZZY_{kind_name}_{axis}", arr, f"the {axis.lower()} fuzzy curve's {what}")
        fuzzy_params = ", const double *tx, const double *ty"
        fuzzy_args = [f", {tables[('X', ax)][0]}, {tables[('Y', ax)][0]}" for ax in ("PITCH", "YAW")]
        helpers += _INTERP_UNIFORM if uniform else _INTERP
        switch = "    f = interp_table(s / FUZZY_WIDTH[a], tx, ty, FUZZY_POINTS);\n    v = GAIN_P2[a] * f;\n"
    local = {
        smc.SMC_SIGN: "",
        smc.SMC_BOUNDARY: "    double z;\n",
        smc.SMC_SUPER_TWISTING: "    double sgn;\n",
        smc.SMC_FUZZY: "    double f;\n",
    }[kind]
    w_param = ", double *w" if kind == smc.SMC_SUPER_TWISTING else ""
    helpers += (
        "\n/* axis a: s = e_dot + C e, the switching term v, the commanded acceleration qdd_d - C e_dot - H s + v */\n"
        f"static double axis_accel(int a, double e, double e_dot, double qdd_d{w_param}{fuzzy_params})\n{{\n"
        "    const double c = GAIN_C[a];\n    const double s = e_dot + c * e;\n    double v;\n"
        f"{local}{switch}    return qdd_d - c * e_dot - GAIN_H[a] * s + v;\n}}\n"
    )
    w_arg = ", s->w" if kind == smc.SMC_SUPER_TWISTING else ""
    fa = fuzzy_args or ["", ""]
    body = (
        f"    const double a0 = axis_accel(0, q[0] - q_d[0], q_dot[0] - q_d_dot[0], q_d_ddot[0]{w_arg}{fa[0]});\n"
        f"    const double a1 = axis_accel(1, q[1] - q_d[1], q_dot[1] - q_d_dot[1], q_d_ddot[1]{w_arg}{fa[1]});\n"
        "    double v[2];\n" + ("    (void)s;\n" if kind != smc.SMC_SUPER_TWISTING else "") + "    (void)t;\n"
        "    inverse_dynamics(cos(q[0]), sin(q[0]), q_dot[0], q_dot[1], a0, a1, v);\n"
        "    volts[0] = clip_volts(v[0], NOM[NOM_VP]);\n    volts[1] = clip_volts(v[1], NOM[NOM_VY]);\n"
    )
    return state, consts + _CLIP + _inverse_dynamics() + helpers, body


def _linspace(x) -> tuple[float, float, float] | None:
    """``(start, step, stop)`` when ``x`` is ``np.linspace(start, stop, len(x))`` bit for bit, else None."""
    import numpy as np

    n = len(x)
    if n < 3:
        return None
    start, stop = float(x[0]), float(x[-1])
    step = (stop - start) / (n - 1)
    nodes = np.arange(n - 1, dtype=float) * step + start
    same = nodes.tobytes() == np.ascontiguousarray(x[:-1], dtype=float).tobytes()
    return (start, step, stop) if same and step > 0 else None


def _pid(ctrl, args) -> tuple[str, str, str]:
    kp, ki, kd, limit, k_inv, _integral, _nom, dt = args
    consts = _pair("GAIN_KP", kp[0], "proportional, N m/rad (Kp_theta, Kp_phi)")
    consts += _pair("GAIN_KI", ki[0], "integral, N m/(rad s) (Ki_theta, Ki_phi)")
    consts += _pair("GAIN_KD", kd[0], "derivative, N m s/rad (Kd_theta, Kd_phi)")
    consts += _pair("INTEGRAL_LIMIT", limit[0], "anti-windup clamp of the error integrals, rad s")
    consts += _array("K_INV", k_inv.ravel(), "the nominal input matrix' inverse, row-major, V/(N m)", per_line=2)
    state = "    double integral[2]; /* the clamped error integrals, rad s (pitch, yaw) */\n"
    helpers = _CLIP + (
        "\n/* axis a: the PID torque before gravity, N m; updates the clamped integral */\n"
        "static double axis_torque(int a, double e, double e_dot, double *integral)\n{\n"
        "    double x = integral[a] + e * CONTROL_PERIOD;\n    const double lim = INTEGRAL_LIMIT[a];\n"
        "    if (x < -lim) {\n        x = -lim;\n    } else if (x > lim) {\n        x = lim;\n    }\n"
        "    integral[a] = x;\n    return -GAIN_KP[a] * e - GAIN_KI[a] * x - GAIN_KD[a] * e_dot;\n}\n"
    )
    body = (
        "    double tau0 = axis_torque(0, q[0] - q_d[0], q_dot[0] - q_d_dot[0], s->integral);\n"
        "    const double tau1 = axis_torque(1, q[1] - q_d[1], q_dot[1] - q_d_dot[1], s->integral);\n"
        "    (void)t;\n    (void)q_d_ddot;\n"
        "    double v[2];\n"
        "    tau0 = tau0 + NOM[NOM_MGL] * cos(q[0]);\n"
        "    if (NOM[NOM_MGZ] != 0.0) {\n        tau0 = tau0 - NOM[NOM_MGZ] * sin(q[0]);\n    }\n"
        "    rotor_volts(K_INV[0] * tau0 + K_INV[1] * tau1, K_INV[2] * tau0 + K_INV[3] * tau1, v);\n"
        "    volts[0] = clip_volts(v[0], NOM[NOM_VP]);\n"
        "    volts[1] = clip_volts(v[1], NOM[NOM_VY]);\n"
    )
    return state, consts + helpers + _ROTOR_VOLTS, body


def _lqr(ctrl, args) -> tuple[str, str, str]:
    feedback, _integral, _nom, dt = args
    f = feedback[0]
    consts = _array(
        "FEEDBACK", f.ravel(), "V = V_ff - K z, K (2 x 6) row-major on z = [e_th, e_th_dot, e_ph, e_ph_dot, "
        "int e_th, int e_ph]", per_line=6,
    )  # fmt: skip
    state = "    double integral[2]; /* the error integrals, rad s (pitch, yaw) */\n"
    terms = [" + ".join(f"FEEDBACK[{6 * r + c}] * z{c}" for c in range(6)) for r in range(2)]
    body = (
        "    const double z0 = q[0] - q_d[0];\n    const double z1 = q_dot[0] - q_d_dot[0];\n"
        "    double z2, z3, z4, z5, fb0, fb1;\n    double ff[2];\n    (void)t;\n"
        "    s->integral[0] = s->integral[0] + z0 * CONTROL_PERIOD;\n    z4 = s->integral[0];\n"
        "    z2 = q[1] - q_d[1];\n    z3 = q_dot[1] - q_d_dot[1];\n"
        "    s->integral[1] = s->integral[1] + z2 * CONTROL_PERIOD;\n    z5 = s->integral[1];\n"
        "    inverse_dynamics(cos(q_d[0]), sin(q_d[0]), q_d_dot[0], q_d_dot[1], q_d_ddot[0], q_d_ddot[1], ff);\n"
        f"    fb0 = {terms[0]};\n    fb1 = {terms[1]};\n"
        "    volts[0] = clip_volts(ff[0] - fb0, NOM[NOM_VP]);\n    volts[1] = clip_volts(ff[1] - fb1, NOM[NOM_VY]);\n"
    )
    return state, consts + _CLIP + _inverse_dynamics(), body


def _fuzzy_pd(ctrl, args) -> tuple[str, str, str]:
    ke, kd, ku, tables, grid, _nom = args
    n = tables.shape[1]
    if tables.shape[2] != n:
        raise InputError(f"fuzzy-pd: the exporter takes square tables, got {tables.shape[1:]}")
    consts = _pair("GAIN_KE", ke[0], "error scaling, 1/rad (Ke_theta, Ke_phi)")
    consts += _pair("GAIN_KD", kd[0], "rate scaling, s/rad (Kd_theta, Kd_phi)")
    consts += _pair("GAIN_KU", ku[0], "output gain, rad/s^2 (Ku_theta, Ku_phi)")
    consts += f"#define TABLE_POINTS {n}\n"
    names = []
    for a, axis in enumerate(("PITCH", "YAW")):
        if a == 1 and tables[1].tobytes() == tables[0].tobytes() and grid[1].tobytes() == grid[0].tobytes():
            names.append(names[0])
            continue
        consts += _array(f"GRID_{axis}", grid[a], f"the {axis.lower()} table's grid [x0, 1/hx, y0, 1/hy]")
        consts += _array(f"TABLE_{axis}", tables[a].ravel(), f"the {axis.lower()} fuzzy surface f(x, y), row-major")
        names.append(axis)
    state = "    double unused; /* this law keeps no state between ticks */\n"
    helpers = (
        _CLIP
        + _inverse_dynamics()
        + _BILINEAR
        + "\n/* axis a: the commanded acceleration qdd_d - Ku f(Ke e, Kd e_dot) */\n"
        "static double axis_accel(int a, double e, double e_dot, double qdd_d, const double *table, "
        "const double grid[4])\n{\n    const double x = GAIN_KE[a] * e;\n    const double y = GAIN_KD[a] * e_dot;\n"
        "    const double f = bilinear(table, TABLE_POINTS, grid, x, y);\n    return qdd_d - GAIN_KU[a] * f;\n}\n"
    )
    p, y = names
    body = (
        "    const double a0 = axis_accel(0, q[0] - q_d[0], q_dot[0] - q_d_dot[0], q_d_ddot[0],\n"
        f"                                 TABLE_{p}, GRID_{p});\n"
        "    const double a1 = axis_accel(1, q[1] - q_d[1], q_dot[1] - q_d_dot[1], q_d_ddot[1],\n"
        f"                                 TABLE_{y}, GRID_{y});\n"
        "    double v[2];\n    (void)s;\n    (void)t;\n"
        "    inverse_dynamics(cos(q[0]), sin(q[0]), q_dot[0], q_dot[1], a0, a1, v);\n"
        "    volts[0] = clip_volts(v[0], NOM[NOM_VP]);\n    volts[1] = clip_volts(v[1], NOM[NOM_VY]);\n"
    )
    return state, consts + helpers, body


# ------------------------------------------------------------ generation
def _law(ctrl) -> tuple[int, tuple]:
    """The controller's compiled law ``(family, args)`` for one environment, or one line why there is none."""
    from heli_mj import controllers

    if type(ctrl) not in controllers.REGISTRY.values():
        raise GainError(
            f"controller {ctrl.name or type(ctrl).__name__!r} is a Python controller: it has no compiled law to "
            f"export; export one of {', '.join(controllers.NAMES)}"
        )
    if len(ctrl.gains) != 1:
        raise GainError(f"{ctrl.name}: export takes one gain record, got {len(ctrl.gains)}")
    ctrl.reset(1)
    law = ctrl.law()
    if law is None:
        raise GainError(f"{ctrl.name} with exact=True evaluates its fuzzy engine in Python: nothing to export")
    return law


def _inverse_dynamics() -> str:
    return INVERSE_DYNAMICS[_nominal_names()]


def _nominal_names() -> tuple[str, ...]:
    """The names of the nominal vector's entries, in order, as heli_mj.controllers.base defines them."""
    from heli_mj.controllers import base

    pairs = sorted((getattr(base, k), k.removeprefix("NOM_")) for k in dir(base) if k.startswith("NOM_"))
    return tuple(name for _, name in pairs)


def generate(ctrl, provenance: Provenance) -> dict[str, str]:
    """The three files' texts for controller ``ctrl`` (built for its scenario), keyed by file name.

    Raises:
      GainError: a controller with no compiled law (a user's Python controller, the exact fuzzy engine).
      InputError: a nominal model the C inverse dynamics does not implement.
    """
    from heli_mj.controllers.base import Controller
    from heli_mj.sim.loop import LAW_FUZZY_PD, LAW_LQR, LAW_PID, LAW_SLIDING

    if not isinstance(ctrl, Controller):
        raise InputError(f"generate takes a controller (heli_mj.make_controller's), got {type(ctrl).__name__}")
    if not isinstance(provenance, Provenance):
        raise InputError(f"generate takes a Provenance record, got {type(provenance).__name__}")
    family, args = _law(ctrl)
    nom = args[-2] if family != LAW_FUZZY_PD else args[-1]
    layout = _nominal_names()
    if layout not in INVERSE_DYNAMICS or len(nom) != len(layout):
        known = "; ".join(f"[{', '.join(k)}]" for k in INVERSE_DYNAMICS)
        raise InputError(
            f"{ctrl.name}: no exported inverse dynamics for the nominal model [{', '.join(layout)}] "
            f"({len(nom)} numbers); the exporter has {known}"
        )
    build = {LAW_SLIDING: _sliding, LAW_PID: _pid, LAW_LQR: _lqr, LAW_FUZZY_PD: _fuzzy_pd}[family]
    state, code, body = build(ctrl, args)
    top = _comment(provenance.lines() + ["", "Generated by heli-mj export; C99, no allocation, no mutable globals."])
    guard = "HELI_CTRL_H"
    header = (
        top + f"#ifndef {guard}\n#define {guard}\n\n#include <stddef.h>\n\n"
        f"#define HELI_CTRL_ABI {ABI} /* the interface's version: heli-mj refuses C of another */\n"
        "#define HELI_CTRL_EXPORT @EXPORT@UL /* this export: its heli_ctrl.c refuses another's header */\n\n"
        "/* The controller's state, complete here so that it can be allocated statically. */\n"
        f"struct heli_ctrl_state {{\n{state}}};\ntypedef struct heli_ctrl_state heli_ctrl_state;\n\n"
        "size_t heli_ctrl_state_size(void);      /* sizeof(heli_ctrl_state), bytes */\n"
        "void heli_ctrl_reset(heli_ctrl_state *s); /* the state at the start of a run */\n"
        "double heli_ctrl_period(void);          /* control period, s */\n"
        "void heli_ctrl_limits(double v_max[2]); /* the voltage limits the volts are clamped to, V (Vp, Vy) */\n"
        "int heli_ctrl_abi(void);                /* HELI_CTRL_ABI, as compiled */\n\n"
        "/* One control tick: q = [theta, phi] rad, q_dot rad/s, the reference q_d, q_d_dot, q_d_ddot; t, s.\n"
        " * Writes volts = [Vp, Vy], clamped to +-heli_ctrl_limits. Error convention e = q - q_d. */\n"
        f"{_STEP_SIGNATURE};\n\n#endif /* {guard} */\n"
    )
    nom_enum = "enum {\n    " + ",\n    ".join(f"NOM_{n}" for n in layout) + "\n};\n"
    source = (
        top + '#include <math.h>\n#include <stddef.h>\n#include <string.h>\n\n#include "heli_ctrl.h"\n\n'
        f"#if !defined(HELI_CTRL_ABI) || HELI_CTRL_ABI != {ABI} || !defined(HELI_CTRL_EXPORT) || "
        "HELI_CTRL_EXPORT != @EXPORT@UL\n"
        '#error "heli_ctrl.h is not the header of this heli_ctrl.c: export the controller again (heli-mj export)"\n'
        "#endif\n\n"
        "/* The constants below are IEEE binary64 doubles: refuse to compile where double is narrower (AVR). */\n"
        "typedef char heli_ctrl_needs_64_bit_double[sizeof(double) == 8 ? 1 : -1];\n\n"
        f"#define CONTROL_PERIOD {c_double(ctrl.dt)} /* s: {ctrl.dt!r} */\n\n"
        "/* The controller's nominal model (heli_mj.controllers.base.nominal_vector): Jp + m l^2, Jy,\n"
        " * m l^2, m g l, Bp, By, Kpp, Kpy, Kyp, Kyy, yaw projection (1: the yaw column carries cos theta),\n"
        " * Vp_max, Vy_max; then what a rig of the family adds (gravity's sin theta part m g lz, the centrifugal\n"
        " * coefficient's s c and c^2 - s^2 parts, the yaw inertia's s c and s^2 parts, and per rotor a\n"
        " * signed-square flag, its force per V^2 and its linear term in V; zeros and ones for the thesis\n"
        " * rig) */\n"
        + nom_enum
        + _array("NOM", nom, "the nominal model: " + ", ".join(f"{k} = {float(v)!r}" for k, v in zip(layout, nom)))
        + "\n"
        + code
        + _API
        + f"\n{_STEP_SIGNATURE}\n{{\n{body}}}\n"
    )
    # the stamp: a digest of both files as written, less the stamp itself (the same inputs give the same bytes)
    stamp = "0x" + hashlib.sha256((header + "\0" + source).encode()).hexdigest()[:8]
    header, source = (text.replace("@EXPORT@", stamp) for text in (header, source))
    return {HEADER: header, SOURCE: source, EXAMPLE: top + _EXAMPLE_MAIN}


_EXAMPLE_MAIN = r"""
/* example_main.c: the exported controller in a microcontroller's main loop.
 *
 * Fill in the three stubs for your board: read_encoders (the pitch and yaw angles, rad), write_pwm (the two
 * motor voltages, V, as PWM duty) and wait_for_tick (block until the next period of heli_ctrl_period(),
 * from a hardware timer). The rates come from backward differences of the angles; the reference here holds
 * the beam level (theta_d = 0, phi_d = 0): replace reference() with your trajectory.
 *
 * Build it with the controller: cc -std=c99 -O2 -ffp-contract=off example_main.c heli_ctrl.c -lm
 */
#include <stddef.h>

#include "heli_ctrl.h"

static heli_ctrl_state controller; /* allocated statically: no heap on the rig */

/* ---- the three stubs: your board's I/O ---- */
static int read_encoders(double q[2])
{
    q[0] = 0.0; /* pitch, rad, from the pitch encoder's count */
    q[1] = 0.0; /* yaw, rad */
    return 0;   /* nonzero: a read failed; the loop stops and writes zero volts */
}

static void write_pwm(const double volts[2])
{
    (void)volts; /* duty = volts / supply voltage, signed, on the pitch and yaw motor drivers */
}

static void wait_for_tick(void)
{
    /* block until the timer's next period (heli_ctrl_period() s); count a missed period, do not catch up */
}

/* ---- the loop ---- */
static void reference(double t, double q_d[2], double q_d_dot[2], double q_d_ddot[2])
{
    (void)t;
    q_d[0] = q_d[1] = 0.0;
    q_d_dot[0] = q_d_dot[1] = 0.0;
    q_d_ddot[0] = q_d_ddot[1] = 0.0;
}

int main(void)
{
    const double dt = heli_ctrl_period();
    const double zero[2] = {0.0, 0.0};
    double q[2], q_prev[2], q_dot[2] = {0.0, 0.0}, q_d[2], q_d_dot[2], q_d_ddot[2], volts[2];
    unsigned long k;

    heli_ctrl_reset(&controller);
    if (read_encoders(q_prev) != 0) {
        write_pwm(zero);
        return 1;
    }
    for (k = 0;; ++k) {
        const double t = (double)k * dt;
        wait_for_tick();
        if (read_encoders(q) != 0) {
            break;
        }
        q_dot[0] = (q[0] - q_prev[0]) / dt;
        q_dot[1] = (q[1] - q_prev[1]) / dt;
        q_prev[0] = q[0];
        q_prev[1] = q[1];
        reference(t, q_d, q_d_dot, q_d_ddot);
        heli_ctrl_step(&controller, t, q, q_dot, q_d, q_d_dot, q_d_ddot, volts);
        write_pwm(volts);
    }
    write_pwm(zero); /* every way out of the loop leaves the motors at zero volts */
    return 1;
}
"""


def _export_entry(p: Path) -> bool:
    """What an earlier export leaves in its folder: the three files (and an older writer's temporaries of them)."""
    if not p.is_file() or p.is_symlink():
        return False
    return p.name in FILES or any(p.name.startswith(f".{Path(n).stem}.") and p.name.endswith(f".tmp{Path(n).suffix}")
                                  for n in FILES)  # fmt: skip


def check_out(out: str | Path) -> Path:
    """Before any work: ``out`` can be written and is new, empty, or an earlier export's folder (one line why not)."""
    from heli_mj.io import check_result_folder, check_target

    folder = check_target(out, "--out", folder=True)
    check_result_folder(folder, "--out", _export_entry)
    return folder


def write(files: dict[str, str], out: str | Path) -> list[Path]:
    """Write :func:`generate`'s files into folder ``out`` whole: into a folder beside it that then takes its place
    (:func:`heli_mj.io.result_folder`), so ``out`` holds this export, or the earlier one, never a mix.

    Raises:
      InputError: ``out`` cannot be written, or holds files that are not an earlier export's (nothing is touched).
    """
    from heli_mj.io import atomic_write_text, result_folder

    if not isinstance(files, dict) or set(files) != set(FILES) or not all(isinstance(files[n], str) for n in FILES):
        raise InputError(f"files must map {', '.join(FILES)} to their texts (what generate returns)")
    folder = check_out(out)
    with result_folder(folder) as staging:
        for name in FILES:
            atomic_write_text(staging / name, files[name])
    return [folder / name for name in FILES]


def _text(value, what: str) -> str | None:
    """An optional argument that names something (a mode): a non-empty str, or None."""
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise InputError(f"{what} must be a non-empty str, got {value!r:.60}")
    return value


def export(
    controller: str,
    out: str | Path,
    *,
    gains: str | Path | None = None,
    fis: str | Sequence[str] | None = None,
    fis_mode: str | None = None,
    scenario: str = "thesis_sine",
    mjcf: str | Path | None = None,
    controller_model: str | None = None,
) -> list[Path]:
    """Build controller ``controller`` as ``heli-mj run`` does and write its C into ``out``.

    Args:
      controller: a built-in name (``smc``, ``bl-smc``, ``sta``, ``fsmc``, ``fuzzy-pd``, ``pid``, ``lqr``).
      out: the output folder: new, empty, or an earlier export's (checked before any work; see :func:`write`).
      gains: a gains JSON file (default: the controller's defaults).
      fis, fis_mode: ``--fis`` files and ``--fis-mode`` (fsmc, fuzzy-pd).
      scenario: preset or TOML file: the control period, voltage limits and the MJCF of the nominal model.
      mjcf, controller_model: as ``heli-mj run --mjcf``, ``--controller-model``.

    Returns the written paths.

    Raises:
      HeliMjError: any argument of the wrong type or value, named with what is allowed (``InputError``,
        ``GainError``, ``FuzzyError``, ``ScenarioError``, ``MissingFileError``, …).
    """
    check_out(out)  # before any work: a folder of someone else's files is never touched
    if not isinstance(controller, str) or not controller.strip():
        from heli_mj.controllers import NAMES

        raise GainError(f"controller {controller!r:.40}: export takes a built-in controller's name, one of "
                        f"{', '.join(NAMES)}")  # fmt: skip
    gains = None if gains is None else path_argument(gains, "--gains")
    mjcf = None if mjcf is None else path_argument(mjcf, "--mjcf")
    path_argument(scenario, "--scenario")  # a preset's name or a file the system can name
    scenario = os.fspath(scenario)
    fis_mode = _text(fis_mode, "fis_mode")
    controller_model = _text(controller_model, "controller_model")
    from heli_mj import controllers
    from heli_mj._version import __version__
    from heli_mj.model.mjcf import default_mjcf
    from heli_mj.sim.scenario import presets, resolve

    if controller.startswith("c:"):
        raise GainError(f"controller {controller!r} is C exported already: copy its folder instead")
    cls = controllers.get(controller)
    if cls not in controllers.REGISTRY.values():
        raise GainError(
            f"controller {controller!r} is a Python controller: it has no compiled law to export; export one of "
            f"{', '.join(controllers.NAMES)}"
        )
    setup = resolve(scenario, mjcf=mjcf, controller_model=controller_model)
    options = {}
    fis_option = None
    if fis is not None or fis_mode is not None:
        fis_option = controllers.FisOption.read(fis, fis_mode or "default")
        controllers.check_fis(controller, fis_option)
        options["fis"] = fis_option
    record = None
    if gains is not None:
        from heli_mj.controllers import load_gains  # as heli-mj run reads --gains: the file's declared controller first

        record = load_gains(controller, str(gains))
    ctrl = controllers.make_controller(controller, record, scenario=setup, **options)
    shipped = setup.scenario.controller_model == "shipped" or setup.mjcf is None
    rig = default_mjcf() if shipped else Path(setup.mjcf)  # the MJCF the nominal model comes from
    is_file = str(scenario) not in presets()
    prov = Provenance(
        version=__version__,
        controller=controller,
        gains=str(gains) if gains is not None else "",
        gains_sha256=sha256_file(gains) if gains is not None else "",
        fis=tuple((p, sha256_file(p)) for p in (fis_option.paths if fis_option else ())),
        fis_mode=fis_option.mode if fis_option else "default",
        scenario=str(scenario),
        scenario_sha256=sha256_file(scenario) if is_file else "",
        rig=f"{rig.name} (shipped)" if shipped else str(rig),
        rig_sha256=sha256_file(rig),
        controller_model=setup.scenario.controller_model,
    )
    return write(generate(ctrl, prov), out)
