"""A rig's model, in one module: its MJCF loaded and compiled, its parameters read back and written.

Loading: ``thrust`` (default) is an MJCF as written (``mjcf/heli2dof.xml``,
the thesis rig, unless a path is given): each rotor is a site actuator (thrust
along its axis plus reaction torque), so the yaw torque carries the geometric
``cos θ`` of the tilted rotors. ``ideal`` is the thesis model: the same bodies,
with the site actuators replaced by fixed tendons whose joint coefficients are
the coupling matrix ``K`` read from the thrust model, so ``τ = K·V`` at every
pitch. A family member whose rotors are a signed square of their speed (the
Aero) gets MuJoCo's gain callback installed (:mod:`heli_mj.rig`).

Parameters: the numbers of thesis Table 5-1 live in one place only,
``mjcf/heli2dof.xml``. :meth:`HeliParams.from_model` reads them back from a
compiled model (masses, inertias, damping, gravity, actuator gears or tendon
coefficients, control ranges); :func:`model_record` reads any member (the
thesis record where it describes the model, else the family's
:class:`~heli_mj.rig.RigParams`), and :func:`param_writes` /
:func:`apply_params` map either record onto a model's fields, so a perturbed
plant or a nominal controller model never re-types a number.

``heli_mj.params`` and ``heli_mj.mjcf`` are the names this module had as two
(they call each other no more); both still import its public names.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Literal

import mujoco
import numpy as np

from heli_mj.errors import MissingFileError, ModelFileError, ParameterError
from heli_mj.names import MODES  # noqa: F401  (re-exported)

if TYPE_CHECKING:
    from heli_mj.rig import RigParams

# Names of the MJCF elements heli-mj relies on (checked in load_model).
PITCH, YAW = "pitch", "yaw"
BEAM_BODY, YAW_BODY = "beam", "yaw_frame"
ACTUATORS = ("Vp", "Vy")

_POSITIVE = ("Jp", "Jy", "m", "l_cm", "g", "Vp_max", "Vy_max")
_NON_NEGATIVE = ("Bp", "By")


@dataclass(frozen=True)
class HeliParams:
    """Parameters of the thesis model (eqs. 3.12-3.13, errata applied).

    Attributes:
      Jp: moment of inertia about the pitch axis through the centre of mass, kg·m².
      Jy: moment of inertia about the yaw axis (excluding m·l²·cos²θ), kg·m².
      Bp: viscous damping about the pitch axis, N·m·s/rad.
      By: viscous damping about the yaw axis, N·m·s/rad.
      Kpp: pitch torque per pitch-motor volt, N·m/V.
      Kyy: yaw torque per yaw-motor volt, N·m/V.
      Kpy: pitch torque per yaw-motor volt, N·m/V.
      Kyp: yaw torque per pitch-motor volt, N·m/V.
      m: total moving mass, kg.
      l_cm: distance from the pivot to the centre of mass along the beam, m.
      g: gravitational acceleration, m/s².
      Vp_max: pitch-motor voltage limit (symmetric), V.
      Vy_max: yaw-motor voltage limit (symmetric), V.
    """

    Jp: float
    Jy: float
    Bp: float
    By: float
    Kpp: float
    Kyy: float
    Kpy: float
    Kyp: float
    m: float
    l_cm: float
    g: float
    Vp_max: float
    Vy_max: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ParameterError(f"parameter {f.name} must be a finite number, got {v!r}")
            object.__setattr__(self, f.name, float(v))
        for name in _POSITIVE:
            if getattr(self, name) <= 0:
                raise ParameterError(f"parameter {name} must be > 0, got {getattr(self, name)}")
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0:
                raise ParameterError(f"parameter {name} must be >= 0, got {getattr(self, name)}")
        if self.Jy < self.Jp / 2:
            raise ParameterError(
                f"Jy = {self.Jy} < Jp/2 = {self.Jp / 2}: no rigid beam has these inertias "
                "(triangle inequality); Jy must be >= Jp/2"
            )
        if abs(self.Kpp * self.Kyy - self.Kpy * self.Kyp) < 1e-12:
            raise ParameterError("the input matrix [[Kpp, Kpy], [Kyp, Kyy]] is singular")

    # ------------------------------------------------------------------ views
    @property
    def input_matrix(self) -> np.ndarray:
        """Joint torques per volt at θ = 0: ``[τθ, τφ] = input_matrix @ [Vp, Vy]``, N·m/V."""
        return np.array([[self.Kpp, self.Kpy], [self.Kyp, self.Kyy]])

    @property
    def v_max(self) -> np.ndarray:
        """Voltage limits ``[Vp_max, Vy_max]``, V."""
        return np.array([self.Vp_max, self.Vy_max])

    def replace(self, **changes: float) -> "HeliParams":
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ParameterError(f"unknown parameter(s) {sorted(unknown)}; allowed: {list(self.as_dict())}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> "HeliParams":
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in values]
        extra = [k for k in values if k not in names]
        if missing or extra:
            raise ParameterError(f"parameters missing {missing}, unknown {extra}; expected {names}")
        return cls(**{n: values[n] for n in names})

    # ------------------------------------------------------------ from MuJoCo
    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "HeliParams":
        """Read the parameters back from a compiled heli2dof model (either mode).

        Raises:
          ModelFileError: if the model lacks a named element or its inertia does
            not give the mass matrix ``diag(Jp + m·l², Jy + m·l²·cos²θ)``.
        """
        ids = model_ids(model)
        _thesis_record(model, ids)
        beam, yawb = ids["beam"], ids["yaw_body"]
        if not np.allclose(model.body_iquat[beam], [1, 0, 0, 0]) or not np.allclose(
            model.body_iquat[yawb], [1, 0, 0, 0]
        ):
            raise ModelFileError("bodies 'beam' and 'yaw_frame' need principal axes aligned with the body frame")
        ipos = model.body_ipos[beam]
        if abs(ipos[1]) > 0 or abs(ipos[2]) > 0:
            raise ModelFileError("the beam's centre of mass must lie on the beam axis (body x)")
        a, jp, a_z = model.body_inertia[beam]
        if not math.isclose(a, a_z, rel_tol=1e-12):
            raise ModelFileError(
                "beam inertia must be diag(a, Jp, a) so that the mass matrix is "
                f"diag(Jp + m·l², Jy + m·l²·cos²θ); got {model.body_inertia[beam]}"
            )
        if np.linalg.norm(model.body_ipos[yawb][:2]) > 0:
            raise ModelFileError("the yaw frame's centre of mass must lie on the yaw axis")
        k = torque_matrix(model, theta=0.0)
        range_p, range_y = model.actuator_ctrlrange[ids["Vp"]], model.actuator_ctrlrange[ids["Vy"]]
        if range_p[0] != -range_p[1] or range_y[0] != -range_y[1]:
            raise ModelFileError("actuator ctrlrange must be symmetric (-V_max V_max)")
        return cls(
            Jp=jp,
            Jy=model.body_inertia[yawb][2] + a,
            Bp=model.dof_damping[ids["pitch_dof"]],
            By=model.dof_damping[ids["yaw_dof"]],
            Kpp=k[0, 0],
            Kpy=k[0, 1],
            Kyp=k[1, 0],
            Kyy=k[1, 1],
            m=model.body_mass[beam],
            l_cm=ipos[0],
            g=-model.opt.gravity[2],
            Vp_max=range_p[1],
            Vy_max=range_y[1],
        )


def _thesis_record(model: mujoco.MjModel, ids: dict[str, int]) -> None:
    """Refuse, in one line, a family member this record cannot describe (signed-square thrust, Coulomb
    friction, a centre of mass off the beam axis): see heli_mj.rig."""
    what = _beyond_thesis(model, ids)
    if what:
        raise ModelFileError(
            f"this MJCF is a rig the thesis model cannot express ({'; '.join(what)}): its parameters are the "
            "family's (heli_mj.rig.RigParams, read by heli_mj.model.model_record); plant modes ideal, analytic and "
            "analytic-thrust, the linear model and identify without --rig take the thesis rig"
        )


def _beyond_thesis(model: mujoco.MjModel, ids: dict[str, int]) -> list[str]:
    """What of a family member the thesis record cannot describe: signed-square thrust, Coulomb friction, a
    centre of mass off the beam axis (an empty list: nothing)."""
    what = []
    for name in ACTUATORS:
        a = ids[name]
        if model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_USER:
            what.append(f"{name}: signed-square thrust")
    constrained = not (model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    if constrained and np.any(model.dof_frictionloss[[ids["pitch_dof"], ids["yaw_dof"]]] > 0):
        what.append("Coulomb friction")
    if model.body_ipos[ids["beam"]][2] != 0:
        what.append("centre of mass off the beam axis")
    return what


def model_record(model: mujoco.MjModel) -> "HeliParams | RigParams":
    """The parameter record of a compiled thrust-mode model: the thesis record (:class:`HeliParams`) where it
    describes the model, otherwise the family's (:class:`heli_mj.rig.RigParams`: signed-square thrust, Coulomb
    friction, a centre of mass off the beam axis).

    Raises:
      ModelFileError: a model neither record describes.
    """
    if _beyond_thesis(model, model_ids(model)):
        from heli_mj.rig import rig_params

        return rig_params(model)
    return HeliParams.from_model(model)


def v_max(params: "HeliParams | RigParams") -> np.ndarray:
    """Either record's voltage limits ``[Vp_max, Vy_max]``, V."""
    return np.array([params.Vp_max, params.Vy_max])


def with_limits(params: "HeliParams | RigParams", Vp_max: float, Vy_max: float) -> "HeliParams | RigParams":
    """Either record with other voltage limits, V (validated again)."""
    return dataclasses.replace(params, Vp_max=float(Vp_max), Vy_max=float(Vy_max))


def model_ids(model: mujoco.MjModel) -> dict[str, int]:
    """Ids of the named elements heli-mj uses; a clear error if one is missing."""

    def need(obj: mujoco.mjtObj, name: str, kind: str) -> int:
        i = mujoco.mj_name2id(model, obj, name)
        if i < 0:
            raise ModelFileError(f"the model has no {kind} named {name!r}")
        return i

    jp = need(mujoco.mjtObj.mjOBJ_JOINT, PITCH, "joint")
    jy = need(mujoco.mjtObj.mjOBJ_JOINT, YAW, "joint")
    ids = {
        "pitch_joint": jp,
        "yaw_joint": jy,
        "pitch_dof": int(model.jnt_dofadr[jp]),
        "yaw_dof": int(model.jnt_dofadr[jy]),
        "pitch_qpos": int(model.jnt_qposadr[jp]),
        "yaw_qpos": int(model.jnt_qposadr[jy]),
        "beam": need(mujoco.mjtObj.mjOBJ_BODY, BEAM_BODY, "body"),
        "yaw_body": need(mujoco.mjtObj.mjOBJ_BODY, YAW_BODY, "body"),
    }
    for name in ACTUATORS:
        ids[name] = need(mujoco.mjtObj.mjOBJ_ACTUATOR, name, "actuator")
    _check_structure(model, ids)
    return ids


ROTOR_SITES = {"Vp": "pitch_rotor", "Vy": "yaw_rotor"}
"""The site each rotor actuator drives in a thrust model (a tendon in the ideal mode)."""


def _check_structure(model: mujoco.MjModel, ids: dict[str, int]) -> None:
    """The plant contract: two hinges (``yaw`` on ``yaw_frame``, ``pitch`` on ``beam`` inside it), and the two
    rotor actuators on their sites (or on tendons); a ModelFileError naming what differs."""
    name = lambda obj, i: mujoco.mj_id2name(model, obj, i) or f"#{i}"  # noqa: E731
    joints = [name(mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    if model.njnt != 2:
        extra = [j for j in joints if j not in (PITCH, YAW)]
        raise ModelFileError(
            f"the model has {model.njnt} joints ({', '.join(joints)}); the plant needs exactly two hinges, "
            f"{YAW!r} and {PITCH!r} (extra: {', '.join(extra)})"
        )
    for jname, key, body in ((YAW, "yaw_joint", "yaw_body"), (PITCH, "pitch_joint", "beam")):
        j = ids[key]
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            kind = mujoco.mjtJoint(model.jnt_type[j]).name.removeprefix("mjJNT_").lower()
            raise ModelFileError(f"joint {jname!r} is a {kind} joint; the plant needs a hinge")
        if model.jnt_bodyid[j] != ids[body]:
            want = BEAM_BODY if body == "beam" else YAW_BODY
            got = name(mujoco.mjtObj.mjOBJ_BODY, model.jnt_bodyid[j])
            raise ModelFileError(f"joint {jname!r} moves body {got!r}; the plant needs it on {want!r}")
    if model.body_parentid[ids["beam"]] != ids["yaw_body"]:
        raise ModelFileError(f"body {BEAM_BODY!r} must be a child of {YAW_BODY!r} (pitch inside yaw)")
    if model.nu != len(ACTUATORS):
        acts = [name(mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(model.nu)]
        raise ModelFileError(
            f"the model has {model.nu} actuators ({', '.join(acts)}); the plant drives exactly {', '.join(ACTUATORS)}"
        )
    for act, site in ROTOR_SITES.items():
        i = ids[act]
        trn = model.actuator_trntype[i]
        if trn == mujoco.mjtTrn.mjTRN_SITE:
            got = name(mujoco.mjtObj.mjOBJ_SITE, model.actuator_trnid[i, 0])
            if got != site:
                raise ModelFileError(f"actuator {act!r} drives site {got!r}; the plant needs site {site!r}")
        elif trn != mujoco.mjtTrn.mjTRN_TENDON:
            kind = mujoco.mjtTrn(trn).name.removeprefix("mjTRN_").lower()
            raise ModelFileError(
                f"actuator {act!r} has a {kind} transmission; the plant needs site {site!r} or a tendon"
            )


def torque_matrix(model: mujoco.MjModel, theta: float = 0.0) -> np.ndarray:
    """Joint torques per volt at pitch ``theta``: rows [pitch, yaw], columns [Vp, Vy].

    Computed from MuJoCo's own actuator moments and gains, so it holds for
    either transmission (site thrust or fixed tendon).
    """
    ids = model_ids(model)
    for name in ACTUATORS:
        i = ids[name]
        if model.actuator_gaintype[i] != mujoco.mjtGain.mjGAIN_FIXED or model.actuator_biastype[i] != 0:
            raise ModelFileError(f"actuator {name!r} must be a motor (fixed gain, no bias)")
    data = mujoco.MjData(model)
    data.qpos[ids["pitch_qpos"]] = theta
    mujoco.mj_forward(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    dofs = [ids["pitch_dof"], ids["yaw_dof"]]
    cols = [ids["Vp"], ids["Vy"]]
    gain = model.actuator_gainprm[cols, 0]
    return moment[np.ix_(cols, dofs)].T * gain


FieldWrite = tuple[str, tuple, object]


def param_writes(model: mujoco.MjModel, params: "HeliParams | RigParams") -> Iterator[FieldWrite]:
    """The model-field writes that give ``model`` the parameters ``params`` (either record).

    Yields ``(field, index, value)``: ``field`` is an MjModel attribute name
    (``opt.gravity`` for the option), ``index`` indexes it. The coupling gains
    scale the model's own transmission (thrust gears or tendon coefficients),
    so a zero entry in the model cannot be made non-zero.
    """
    from heli_mj.rig import RigParams

    if isinstance(params, RigParams):
        yield from _rig_writes(model, params)
        return
    ids = model_ids(model)
    beam, yawb = ids["beam"], ids["yaw_body"]
    a = min(params.Jp, params.Jy)  # beam inertia about its own x and z axes (mjcf/README.md)
    yield "body_mass", (beam,), params.m
    yield "body_ipos", (beam, 0), params.l_cm
    yield "body_inertia", (beam,), np.array([a, params.Jp, a])
    yield "body_inertia", (yawb,), np.full(3, params.Jy - a)
    yield "dof_damping", (ids["pitch_dof"],), params.Bp
    yield "dof_damping", (ids["yaw_dof"],), params.By
    yield "opt.gravity", (2,), -params.g
    yield "actuator_ctrlrange", (ids["Vp"],), np.array([-params.Vp_max, params.Vp_max])
    yield "actuator_ctrlrange", (ids["Vy"],), np.array([-params.Vy_max, params.Vy_max])
    k_old = torque_matrix(model, 0.0)
    k_new = params.input_matrix
    for col, name in enumerate(ACTUATORS):
        act = ids[name]
        if model.actuator_trntype[act] == mujoco.mjtTrn.mjTRN_TENDON:
            tendon = model.actuator_trnid[act, 0]
            adr, num = model.tendon_adr[tendon], model.tendon_num[tendon]
            for w in range(adr, adr + num):
                dof = model.jnt_dofadr[model.wrap_objid[w]]
                row = 0 if dof == ids["pitch_dof"] else 1
                yield "wrap_prm", (w,), _scaled(model.wrap_prm[w], k_old[row, col], k_new[row, col], name)
        else:
            # site thrust: gear[0:3] is the thrust (own-axis torque k_old[own]),
            # gear[3:6] the reaction torque (cross-axis torque k_old[cross]).
            own, cross = (0, 1) if col == 0 else (1, 0)
            gear = model.actuator_gear[act].copy()
            gear[:3] = _scaled(gear[:3], k_old[own, col], k_new[own, col], name)
            gear[3:] = _scaled(gear[3:], k_old[cross, col], k_new[cross, col], name)
            yield "actuator_gear", (act,), gear


def _rig_writes(model: mujoco.MjModel, p: "RigParams") -> Iterator[FieldWrite]:
    """:func:`param_writes` of a family member's record (:func:`heli_mj.rig.rig_params` read backwards).

    The beam keeps its inertia about its own axis ``a`` (the record holds ``Mpp``, ``Jc`` and ``Jy``, not
    ``a``): the beam's inertia is ``diag(a, Mpp − m·(lx² + lz²), a + Jc)`` and the yaw frame's ``Jy − a``
    about the yaw axis. The friction constraint's ``R`` and ``b`` follow from the model's own solver settings
    (MuJoCo recomputes them), so ``Rp``, ``Ry``, ``bp``, ``by`` are not written.
    """
    from heli_mj.rig import rig_params

    ids = model_ids(model)
    old = rig_params(model)
    beam, yawb = ids["beam"], ids["yaw_body"]
    a = float(model.body_inertia[beam][0])
    jp = p.Mpp - p.m * (p.lx * p.lx + p.lz * p.lz)
    if not (p.m > 0 and jp > 0 and p.Jy - a > 0 and p.Jc + a > 0):
        raise ParameterError(f"non-physical rig parameters: m = {p.m}, pitch inertia about the centre of mass "
                             f"{jp}, yaw frame {p.Jy - a}, beam normal {p.Jc + a} (all must be > 0)")  # fmt: skip
    for name in ("Bp", "By", "Fp", "Fy", "gain_p", "gain_y", "tau_p", "tau_y", "Vp_max", "Vy_max", "g"):
        if not getattr(p, name) >= 0:
            raise ParameterError(f"parameter {name} must be >= 0, got {getattr(p, name)}")
    if (p.map_p, p.map_y) != (old.map_p, old.map_y):
        raise ParameterError(f"the rotors' thrust maps are the model's ({old.map_p}, {old.map_y}), not writable")
    yield "body_mass", (beam,), p.m
    yield "body_ipos", (beam,), np.array([p.lx, 0.0, p.lz])
    yield "body_inertia", (beam,), np.array([a, jp, a + p.Jc])
    yaw_inertia = model.body_inertia[yawb].copy()
    yaw_inertia[2] = p.Jy - a
    yield "body_inertia", (yawb,), yaw_inertia
    yield "dof_damping", (ids["pitch_dof"],), p.Bp
    yield "dof_damping", (ids["yaw_dof"],), p.By
    for dof, f, f_old in ((ids["pitch_dof"], p.Fp, old.Fp), (ids["yaw_dof"], p.Fy, old.Fy)):
        if f != f_old:
            if f_old == 0.0:
                raise ParameterError("Coulomb friction on a joint without it in this model (constraint solver off)")
            yield "dof_frictionloss", (dof,), f
    yield "opt.gravity", (2,), -p.g
    new_k = np.array([[p.Kpp, p.Kpy], [p.Kyp, p.Kyy]])
    old_k = np.array([[old.Kpp, old.Kpy], [old.Kyp, old.Kyy]])
    for col, name in enumerate(ACTUATORS):
        act = ids[name]
        gain, tau, tau_old = (p.gain_p, p.tau_p, old.tau_p) if col == 0 else (p.gain_y, p.tau_y, old.tau_y)
        vmax = p.Vp_max if col == 0 else p.Vy_max
        yield "actuator_ctrlrange", (act,), np.array([-vmax, vmax])
        yield "actuator_gainprm", (act, 0), gain
        spin, sq = (p.spin_p, p.map_p) if col == 0 else (p.spin_y, p.map_y)
        if sq == "signed-square":  # the rotor's inertia × speed per volt (heli_mj.rig's passive-force callback)
            yield "actuator_gainprm", (act, 1), spin
        if tau != tau_old:
            if tau_old == 0.0 or tau == 0.0:
                raise ParameterError(f"actuator {name!r}: a motor lag is the model's structure (dyntype), not writable")
            yield "actuator_dynprm", (act, 0), tau
        own, cross = (0, 1) if col == 0 else (1, 0)
        gear = model.actuator_gear[act].copy()
        gear[:3] = _scaled(gear[:3], old_k[own, col], new_k[own, col], name)
        gear[3:] = _scaled(gear[3:], old_k[cross, col], new_k[cross, col], name)
        yield "actuator_gear", (act,), gear


def _scaled(value, old: float, new: float, name: str):
    if old == 0.0:
        if new != 0.0:
            raise ParameterError(f"actuator {name!r} has no path for a non-zero coupling {new} in this model")
        return value
    return value * (new / old)


def apply_params(model: mujoco.MjModel, params: "HeliParams | RigParams") -> mujoco.MjModel:
    """Write ``params`` into ``model`` in place (and recompute its constants)."""
    for field, index, value in list(param_writes(model, params)):
        target = model.opt if field.startswith("opt.") else model
        arr = getattr(target, field.removeprefix("opt."))
        arr[index] = value
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


# ------------------------------------------------------------- loading
Mode = Literal["thrust", "ideal"]


def mjcf_dir() -> Path:
    """Folder holding the MJCF files, installed or in a source checkout."""
    here = Path(__file__).resolve().parent
    installed = here / "_mjcf"  # where `pip install .` puts the top-level mjcf/ folder
    if (installed / "heli2dof.xml").is_file():
        return installed
    return here.parent / "mjcf"  # source checkout or editable install


def default_mjcf() -> Path:
    """Path of ``heli2dof.xml``."""
    return mjcf_dir() / "heli2dof.xml"


def scene_mjcf() -> Path:
    """Path of ``scene.xml`` (the helicopter plus floor and light, for rendering)."""
    return mjcf_dir() / "scene.xml"


def load_spec(path: str | os.PathLike | None = None) -> mujoco.MjSpec:
    """Parse an MJCF file into an MjSpec with one-line errors."""
    p = Path(path) if path is not None else default_mjcf()
    if not p.is_file():
        raise MissingFileError(f"MJCF file not found: {p}")
    from heli_mj.mjlog import quiet

    try:
        with quiet():  # MuJoCo would append its parser's warnings to MUJOCO_LOG.TXT in the working directory
            return mujoco.MjSpec.from_file(str(p))
    except Exception as exc:  # mujoco raises ValueError with a multi-line message
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelFileError(f"cannot parse MJCF {p}: {first}") from None


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    from heli_mj.mjlog import quiet

    try:
        with quiet():
            return spec.compile()
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelFileError(f"cannot compile {what}: {first}") from None


def load_model(
    mode: Mode = "thrust",
    *,
    path: str | os.PathLike | None = None,
    params: HeliParams | None = None,
    motor_tau: float | None = None,
    timestep: float | None = None,
    payload_mass: float = 0.0,
    payload_position: float | None = None,
) -> mujoco.MjModel:
    """Compile the helicopter model.

    Args:
      mode: ``"thrust"`` (site thrust actuators, yaw torque ∝ cos θ) or
        ``"ideal"`` (fixed tendons carrying ``K`` exactly, the thesis model).
      path: an MJCF file with the same named elements; default ``heli2dof.xml``.
      params: parameters to write into the model instead of the file's own.
      motor_tau: first-order motor lag time constant in seconds (MuJoCo
        ``dyntype="filter"``), or None for none.
      timestep: physics step in seconds, or None for the file's.
      payload_mass: a point mass (kg) added on the beam axis at
        ``payload_position`` (m from the pivot), as a body ``payload``; it is
        not part of :class:`HeliParams` (an unmodelled load for the controller).

    Raises:
      ModelFileError: missing/malformed file or a missing named element.
      ParameterError: a non-positive ``motor_tau`` or ``timestep``.
    """
    if mode not in MODES:
        raise ParameterError(f"unknown plant mode {mode!r}; allowed: {', '.join(MODES)}")
    spec = load_spec(path)
    where = str(path) if path is not None else "heli2dof.xml"
    if timestep is not None:
        if not timestep > 0:
            raise ParameterError(f"timestep must be > 0 s, got {timestep}")
        spec.option.timestep = float(timestep)
    if mode == "ideal":
        thrust = _compile(spec.copy() if hasattr(spec, "copy") else load_spec(path), where)
        model_ids(thrust)
        _make_ideal(spec, torque_matrix(thrust, 0.0))
    if motor_tau is not None:
        if not motor_tau > 0:
            raise ParameterError(f"motor_tau must be > 0 s, got {motor_tau}")
        for name in ACTUATORS:
            act = spec.actuator(name)
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTER
            act.dynprm[0] = float(motor_tau)
    if payload_mass:
        if not payload_mass > 0:
            raise ParameterError(f"payload_mass must be >= 0 kg, got {payload_mass}")
        beam = spec.body("beam")
        if beam is None:
            raise ModelFileError("the model has no body named 'beam'")
        if payload_position is None:
            rotor = spec.site("pitch_rotor")
            if rotor is None:
                raise ModelFileError("the model has no site named 'pitch_rotor' to put the payload at")
            payload_position = float(rotor.pos[0])
        body = beam.add_body(name="payload", pos=[float(payload_position), 0.0, 0.0])
        body.mass = float(payload_mass)
        body.ipos = [0.0, 0.0, 0.0]
        body.inertia = [1e-7, 1e-7, 1e-7]  # a point mass, numerically
        body.explicitinertial = True
        body.add_geom(
            name="payload",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.02, 0, 0],
            rgba=[0.9, 0.6, 0.1, 1],
            contype=0,
            conaffinity=0,
            group=2,
        )
    model = _compile(spec, where)
    model_ids(model)
    from heli_mj.rig import install_signed_square, needs_signed_square

    if needs_signed_square(model):  # a rotor whose thrust is a signed square of its speed (mjcf/aero.xml)
        install_signed_square()
    if params is not None:
        apply_params(model, params)
    return model


def _make_ideal(spec: mujoco.MjSpec, k) -> None:
    """Replace the site actuators by motors on fixed tendons carrying ``k``."""
    for col, name in enumerate(ACTUATORS):
        old = spec.actuator(name)
        if old is None:
            raise ModelFileError(f"the model has no actuator named {name!r}")
        ctrlrange = list(old.ctrlrange)
        spec.delete(old)
        tendon = spec.add_tendon(name=f"{name}_coupling")
        tendon.wrap_joint(PITCH, float(k[0, col]))
        tendon.wrap_joint(YAW, float(k[1, col]))
        act = spec.add_actuator(name=name, target=tendon.name)
        act.trntype = mujoco.mjtTrn.mjTRN_TENDON
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = ctrlrange


@functools.lru_cache(maxsize=8)
def _model_at(key: tuple) -> mujoco.MjModel:
    return load_model("thrust", path=key[0])


def _model(path: str | os.PathLike | None = None) -> mujoco.MjModel:
    """The thrust model of ``path`` (default ``heli2dof.xml``), cached while the file is unchanged."""
    p = Path(path).resolve() if path is not None else default_mjcf()
    try:
        st = p.stat()
    except OSError:
        raise MissingFileError(f"MJCF file not found: {p}") from None
    return _model_at((str(p), st.st_mtime_ns, st.st_size))


def mjcf_digest(path: str | os.PathLike | None = None) -> str:
    """SHA-256 of an MJCF file's bytes (default ``heli2dof.xml``): what a checkpoint records of its model."""
    import hashlib

    p = Path(path) if path is not None else default_mjcf()
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise MissingFileError(f"MJCF file not readable: {p}: {exc.strerror or exc}") from None


def nominal_params(path: str | os.PathLike | None = None) -> "HeliParams | RigParams":
    """The parameters an MJCF file carries (default ``heli2dof.xml``: Table 5-1), cached: the thesis record, or
    a family member's (:class:`heli_mj.rig.RigParams`) where the thesis record cannot describe the file
    (:func:`heli_mj.params.model_record`)."""
    return _nominal(_model(path))


@functools.lru_cache(maxsize=8)
def _nominal(model: mujoco.MjModel) -> "HeliParams | RigParams":
    return model_record(model)


def model_timestep(path: str | os.PathLike | None = None) -> float:
    """The physics step of an MJCF file (default ``heli2dof.xml``), s."""
    return float(_model(path).opt.timestep)


def nose_position(path: str | os.PathLike | None = None) -> float:
    """Distance of the pitch rotor (site ``pitch_rotor``) from the pivot along the beam, m."""
    return float(_model(path).site("pitch_rotor").pos[0])
