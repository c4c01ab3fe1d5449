"""A rig's MJCF loaded and compiled (``thrust`` and ``ideal`` modes), and the family's shipped members.

Loading: ``thrust`` (default) is an MJCF as written (``mjcf/heli2dof.xml``,
the thesis rig, unless a path is given): each rotor is a site actuator (thrust
along its axis plus reaction torque), so the yaw torque carries the geometric
``cos θ`` of the tilted rotors. ``ideal`` is the thesis model: the same bodies,
with the site actuators replaced by fixed tendons whose joint coefficients are
the coupling matrix ``K`` read from the thrust model, so ``τ = K·V`` at every
pitch. A family member whose rotors are a signed square of their speed (the
Aero) gets MuJoCo's gain callback installed (:mod:`heli_mj.model`).

The family's members (:data:`RIGS`) are MJCFs with the element names of ``mjcf/heli2dof.xml``;
``--rig NAME`` picks one.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Literal

import mujoco

from heli_mj.errors import MissingFileError, ModelFileError, ParameterError
from heli_mj.model.callbacks import install_signed_square, needs_callbacks
from heli_mj.model.params import (
    ACTUATORS,
    PITCH,
    SIGNED_SQUARE,
    YAW,
    HeliParams,
    RigParams,
    apply_params,
    model_ids,
    model_record,
    rig_params,
    torque_matrix,
)
from heli_mj.names import MODES, RIGS  # noqa: F401  (re-exported)


def rig_mjcf(name: str) -> Path:
    """The MJCF file of a shipped member (:data:`RIGS`); a ParameterError naming the members otherwise."""
    if name not in RIGS:
        raise ParameterError(f"--rig {name!r}: unknown rig; allowed: {', '.join(RIGS)}")
    return mjcf_dir() / RIGS[name]


# ------------------------------------------------------------- loading
Mode = Literal["thrust", "ideal"]


def mjcf_dir() -> Path:
    """Folder holding the MJCF files, installed or in a source checkout."""
    here = Path(__file__).resolve().parent.parent  # heli_mj/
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

    if needs_callbacks(model):  # a rotor whose thrust is a signed square of its speed (mjcf/aero.xml), stiction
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
    a family member's (:class:`heli_mj.model.params.RigParams`) where the thesis record cannot describe the file
    (:func:`heli_mj.model.params.model_record`)."""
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


def thesis_expressible(path: str | os.PathLike) -> bool:
    """Whether the thesis record (:class:`heli_mj.model.params.HeliParams`) describes this MJCF: linear rotors without
    lag, no Coulomb friction, the centre of mass on the beam axis."""
    from heli_mj.model.params import HeliParams

    p = rig_params(load_rig(path))
    if (p.lags or p.Fp or p.Fy or p.stiction_p or p.stiction_y or p.lz or p.Jc or p.tilt or p.spin_p or p.spin_y
            or SIGNED_SQUARE in (p.map_p, p.map_y)):  # fmt: skip
        return False
    HeliParams.from_model(load_rig(path))  # its own checks, with their messages
    return True


def load_rig(path: str | os.PathLike, timestep: float | None = None):
    """Compile a member's MJCF (installing the signed-square gain when it needs one)."""
    return load_model("thrust", path=path, timestep=timestep)


