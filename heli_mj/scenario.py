"""Scenarios as data: reference trajectories, disturbances and run settings in TOML.

A scenario file (see ``scenarios/*.toml``)::

    name = "thesis_sine"
    duration = 15.0          # s
    dt = 0.001               # physics step, s (default: the MJCF's timestep)
    control_rate = 1000.0    # Hz; 1/control_rate must be a multiple of dt
    plant = "thrust"         # thrust | ideal | analytic
    initial_state = [0.0, 0.0, 0.0, 0.0]   # [θ, θ̇, φ, φ̇]

    [reference.pitch]        # and [reference.yaw]
    type = "sine"            # sine | step | square | smooth_step | file
    amplitude = 1.0
    frequency = 2.0          # rad/s
    phase = 0.0              # rad

    [disturbance]            # optional; torques in N·m entering as −d (eq. 3.12)
    type = "sine"            # none | sine | constant
    amplitude = [1.0, 1.0]   # [pitch, yaw]
    frequency = [1.0, 1.0]   # rad/s
    phase = [0.0, 1.5707963267948966]
    start = 5.0
    stop = 25.0

    [actuator]               # optional
    Vp_max = 25.0            # V (default: the MJCF's ctrlrange)
    Vy_max = 15.0
    motor_tau = 0.0          # s, 0 = no motor lag

    [limits]                 # optional: an environment beyond these has diverged
    pitch = 1.5707963267948966   # |θ| rad
    rate = 50.0                  # |θ̇|, |φ̇| rad/s

    [sensors]                # optional, all off by default (heli_mj.sensors)
    encoder_counts = 4096    # counts per revolution; 0 = exact angles
    noise = [0.0005, 0.0005] # rad, std of the angle noise [pitch, yaw]
    delay = 0                # control delay, ticks
    estimator = "kalman"     # none | derivative | kalman: how the controller gets rates
    derivative_tau = 0.01    # s
    kalman_accel_std = 50.0  # rad/s²
    seed = 0

    [payload]                # optional: a point mass on the beam (MuJoCo plants only)
    mass = 0.0               # kg
    position = 0.2           # m from the pivot along the beam (default: at the pitch rotor)

Every field is checked; a bad one raises :class:`ScenarioError` naming the
field and the allowed values.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from heli_mj.errors import HeliMjError
from heli_mj.mjcf import model_timestep, nominal_params, nose_position
from heli_mj.sensors import SensorConfig, SensorError

PLANTS = ("thrust", "ideal", "analytic")
REFERENCE_TYPES = ("sine", "step", "square", "smooth_step", "file")
DISTURBANCE_TYPES = ("none", "sine", "constant")


class ScenarioError(HeliMjError):
    """A scenario file or preset with a missing, unknown or invalid field."""


def scenarios_dir() -> Path:
    """Folder of the preset scenarios (installed with the package, or the source tree's)."""
    here = Path(__file__).resolve().parent
    installed = here / "_scenarios"
    return installed if installed.is_dir() else here.parent / "scenarios"


def presets() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in scenarios_dir().glob("*.toml")))


# ----------------------------------------------------------------- pieces
@dataclass(frozen=True)
class AxisReference:
    """Reference of one axis. Units: rad, rad/s (``frequency``), s.

    Attributes:
      type: sine | step | square | smooth_step | file.
      amplitude: sine/square amplitude, rad.
      frequency: sine angular frequency, rad/s.
      phase: sine phase, rad (yaw ``cos 0.5t`` is phase π/2).
      offset: added to every type, rad.
      value: step / smooth_step final value, rad (from ``offset``).
      time: step time, s.
      rise: smooth_step rise time, s (quintic, zero velocity and acceleration at both ends).
      period: square-wave period, s.
      file: CSV with columns ``t`` and the axis name (``pitch``/``yaw``), rad; linear
        interpolation, derivatives by central differences of the interpolant.
    """

    type: str = "sine"
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    offset: float = 0.0
    value: float = 0.0
    time: float = 0.0
    rise: float = 1.0
    period: float = 1.0
    file: str = ""


@dataclass(frozen=True)
class Disturbance:
    """External torque ``d = [dθ, dφ]`` (N·m), on during ``start < t < stop``.

    Attributes:
      type: none | sine | constant.
      amplitude, frequency, phase: per axis, for ``sine``: ``A·sin(ω t + φ)``.
      value: per axis, for ``constant``.
      start, stop: the window, s (exclusive, as Appendix B's ``t > 5 && t < 25``).
    """

    type: str = "none"
    amplitude: tuple[float, float] = (0.0, 0.0)
    frequency: tuple[float, float] = (0.0, 0.0)
    phase: tuple[float, float] = (0.0, 0.0)
    value: tuple[float, float] = (0.0, 0.0)
    start: float = 0.0
    stop: float = math.inf


@dataclass(frozen=True)
class Scenario:
    """A closed-loop experiment.

    Attributes:
      name: its name.
      duration: simulated time, s.
      dt: physics step, s (None: the MJCF's timestep).
      control_rate: controller rate, Hz (zero-order hold between ticks).
      plant: thrust | ideal | analytic.
      initial_state: ``[θ, θ̇, φ, φ̇]``.
      pitch, yaw: the references.
      disturbance: the external torques.
      Vp_max, Vy_max: actuator limits, V, for plant and controller (None: the MJCF's ctrlrange).
      motor_tau: motor lag, s (0: none).
      pitch_limit: |θ| beyond which an environment has diverged, rad.
      rate_limit: |θ̇| or |φ̇| beyond which an environment has diverged, rad/s.
      sensors: encoder, noise, delay and estimator settings (:class:`SensorConfig`).
      payload_mass: point mass on the beam, kg (unknown to the controller).
      payload_position: its distance from the pivot along the beam, m (None: at the pitch rotor).

    Defaults left as None are filled from the compiled MJCF when the scenario is
    validated, so a resolved scenario never carries a second copy of a model number.
      source: the file it was read from, if any.
    """

    name: str
    duration: float
    dt: float | None = None
    control_rate: float = 1000.0
    plant: str = "thrust"
    initial_state: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    pitch: AxisReference = field(default_factory=AxisReference)
    yaw: AxisReference = field(default_factory=AxisReference)
    disturbance: Disturbance = field(default_factory=Disturbance)
    Vp_max: float | None = None
    Vy_max: float | None = None
    motor_tau: float = 0.0
    pitch_limit: float = math.pi / 2
    rate_limit: float = 50.0
    sensors: SensorConfig = field(default_factory=SensorConfig)
    payload_mass: float = 0.0
    payload_position: float | None = None
    source: str = ""

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return int(round(1.0 / (self.control_rate * self.dt)))

    @property
    def control_dt(self) -> float:
        return self.substeps * self.dt

    @property
    def n_ticks(self) -> int:
        return int(round(self.duration / self.control_dt))

    def times(self) -> np.ndarray:
        """Control-tick times ``(T,)``, s."""
        return np.arange(self.n_ticks) * self.control_dt

    def reference(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q_d, q̇_d, q̈_d`` at times ``t``, each ``(T, 2)`` ``[θ, φ]``."""
        base = Path(self.source).parent if self.source else Path.cwd()
        cols = [_axis_reference(r, t, axis, base) for axis, r in (("pitch", self.pitch), ("yaw", self.yaw))]
        return tuple(np.stack([c[i] for c in cols], axis=1) for i in range(3))

    def disturbance_at(self, t: np.ndarray) -> np.ndarray:
        """``d(t)`` ``(T, 2)`` N·m."""
        d = self.disturbance
        t = np.asarray(t, dtype=float)
        on = ((t > d.start) & (t < d.stop))[:, None]
        if d.type == "none":
            return np.zeros((t.size, 2))
        if d.type == "sine":
            val = np.array(d.amplitude) * np.sin(np.outer(t, d.frequency) + np.array(d.phase))
        else:
            val = np.broadcast_to(np.array(d.value, dtype=float), (t.size, 2))
        return np.where(on, val, 0.0)

    # --------------------------------------------------------------- I/O
    def to_toml(self) -> str:
        """The resolved scenario as TOML (readable back by :func:`load`)."""
        top = {
            "name": self.name,
            "duration": self.duration,
            "dt": self.dt,
            "control_rate": self.control_rate,
            "plant": self.plant,
            "initial_state": list(self.initial_state),
        }
        lines = [f"{k} = {_toml_value(v)}" for k, v in top.items()]
        for axis in ("pitch", "yaw"):
            lines += ["", f"[reference.{axis}]"]
            ref = getattr(self, axis)
            lines += [f"{k} = {_toml_value(v)}" for k, v in _nondefault(ref, AxisReference).items()]
        lines += ["", "[disturbance]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in _nondefault(self.disturbance, Disturbance).items()]
        lines += ["", "[actuator]", f"Vp_max = {self.Vp_max!r}", f"Vy_max = {self.Vy_max!r}"]
        lines += [f"motor_tau = {self.motor_tau!r}"]
        lines += ["", "[limits]", f"pitch = {self.pitch_limit!r}", f"rate = {self.rate_limit!r}"]
        sens = self.sensors
        lines += [
            "",
            "[sensors]",
            f"encoder_counts = {sens.encoder_counts}",
            f"noise = {_toml_value(sens.noise)}",
            f"delay = {sens.delay}",
            f"estimator = {_toml_value(sens.estimator)}",
            f"derivative_tau = {sens.derivative_tau!r}",
            f"kalman_accel_std = {sens.kalman_accel_std!r}",
            f"seed = {sens.seed}",
        ]
        lines += ["", "[payload]", f"mass = {self.payload_mass!r}", f"position = {self.payload_position!r}"]
        return "\n".join(lines) + "\n"

    def replace(self, **changes) -> "Scenario":
        return _validated(dataclasses.replace(self, **changes))


def _nondefault(obj, cls) -> dict:
    out = {"type": obj.type}
    default = cls()
    for f in dataclasses.fields(cls):
        v = getattr(obj, f.name)
        if f.name != "type" and v != getattr(default, f.name):
            out[f.name] = v
    return out


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(float(v)) if isinstance(v, (int, float)) else str(v)


def _axis_reference(r: AxisReference, t: np.ndarray, axis: str, base: Path):
    z = np.zeros_like(t)
    if r.type == "sine":
        w = r.frequency
        arg = w * t + r.phase
        return r.offset + r.amplitude * np.sin(arg), r.amplitude * w * np.cos(arg), -r.amplitude * w * w * np.sin(arg)
    if r.type == "step":
        return r.offset + np.where(t >= r.time, r.value, 0.0), z, z.copy()
    if r.type == "square":
        phase = np.mod(t, r.period) < 0.5 * r.period
        return r.offset + np.where(phase, r.amplitude, -r.amplitude), z, z.copy()
    if r.type == "smooth_step":
        u = np.clip((t - r.time) / r.rise, 0.0, 1.0)
        inside = (t > r.time) & (t < r.time + r.rise)
        pos = 10 * u**3 - 15 * u**4 + 6 * u**5
        vel = np.where(inside, (30 * u**2 - 60 * u**3 + 30 * u**4) / r.rise, 0.0)
        acc = np.where(inside, (60 * u - 180 * u**2 + 120 * u**3) / r.rise**2, 0.0)
        return r.offset + r.value * pos, r.value * vel, r.value * acc
    # file
    ts, ys = _read_reference_csv(base / r.file if not os.path.isabs(r.file) else Path(r.file), axis)
    pos = np.interp(t, ts, ys)
    h = max(1e-4, float(np.min(np.diff(ts))) / 2)
    vel = (np.interp(t + h, ts, ys) - np.interp(t - h, ts, ys)) / (2 * h)
    acc = (np.interp(t + h, ts, ys) - 2 * pos + np.interp(t - h, ts, ys)) / (h * h)
    return r.offset + pos, vel, acc


def _read_reference_csv(path: Path, axis: str) -> tuple[np.ndarray, np.ndarray]:
    if not path.is_file():
        raise ScenarioError(f"reference.{axis}.file: file not found: {path}")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "t" not in rows[0] or axis not in rows[0]:
        raise ScenarioError(f"reference.{axis}.file: {path} needs a header with columns 't' and '{axis}'")
    try:
        ts = np.array([float(r["t"]) for r in rows])
        ys = np.array([float(r[axis]) for r in rows])
    except ValueError as exc:
        raise ScenarioError(f"reference.{axis}.file: {path}: {exc}") from None
    if ts.size < 2 or np.any(np.diff(ts) <= 0) or not np.all(np.isfinite(ys)):
        raise ScenarioError(f"reference.{axis}.file: {path}: 't' must increase and values be finite")
    return ts, ys


# ------------------------------------------------------------- loading
_TOP = {
    "name",
    "duration",
    "dt",
    "control_rate",
    "plant",
    "initial_state",
    "reference",
    "disturbance",
    "actuator",
    "limits",
    "sensors",
    "payload",
}


def load(name_or_path: str | os.PathLike) -> Scenario:
    """A preset by name (``thesis_sine`` …) or a TOML file by path."""
    text = str(name_or_path)
    path = Path(text)
    if not path.suffix and not path.exists():
        if text not in presets():
            raise ScenarioError(f"unknown scenario {text!r}; presets: {', '.join(presets())}, or a .toml path")
        path = scenarios_dir() / f"{text}.toml"
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from None
    return from_dict(data, source=str(path.resolve()))


def from_dict(data: dict, source: str = "") -> Scenario:
    """Build and validate a scenario from parsed TOML."""
    unknown = set(data) - _TOP
    if unknown:
        raise ScenarioError(f"unknown field(s) {sorted(unknown)}; allowed: {sorted(_TOP)}")
    for key in ("name", "duration"):
        if key not in data:
            raise ScenarioError(f"missing field {key!r}")
    refs = data.get("reference", {})
    _expect_table("reference", refs)
    bad = set(refs) - {"pitch", "yaw"}
    if bad:
        raise ScenarioError(f"reference: unknown axis {sorted(bad)}; allowed: pitch, yaw")
    axes = {
        axis: _build(AxisReference, f"reference.{axis}", refs.get(axis, {"type": "step"})) for axis in ("pitch", "yaw")
    }
    dist = _build(Disturbance, "disturbance", data.get("disturbance", {"type": "none"}))
    act = data.get("actuator", {})
    _expect_table("actuator", act)
    _no_extra("actuator", act, {"Vp_max", "Vy_max", "motor_tau"})
    lim = data.get("limits", {})
    _expect_table("limits", lim)
    _no_extra("limits", lim, {"pitch", "rate"})
    sensors = _sensors(data.get("sensors", {}))
    pay = data.get("payload", {})
    _expect_table("payload", pay)
    _no_extra("payload", pay, {"mass", "position"})
    given = {
        "dt": ("dt", data),
        "control_rate": ("control_rate", data),
        "plant": ("plant", data),
        "Vp_max": ("Vp_max", act),
        "Vy_max": ("Vy_max", act),
        "motor_tau": ("motor_tau", act),
        "pitch_limit": ("pitch", lim),
        "rate_limit": ("rate", lim),
        "payload_mass": ("mass", pay),
        "payload_position": ("position", pay),
    }
    where = {
        "Vp_max": "actuator.",
        "Vy_max": "actuator.",
        "motor_tau": "actuator.",
        "pitch_limit": "limits.",
        "rate_limit": "limits.",
        "payload_mass": "payload.",
        "payload_position": "payload.",
    }
    kw = {}  # only what the file says: every default lives in the Scenario dataclass (or the MJCF)
    for name, (key, table) in given.items():
        if key in table:
            kw[name] = table[key] if name == "plant" else _num(where.get(name, "") + key, table[key])
    if "initial_state" in data:
        kw["initial_state"] = tuple(_num(f"initial_state[{i}]", v) for i, v in enumerate(data["initial_state"]))
    try:
        sc = Scenario(
            name=str(data["name"]),
            duration=_num("duration", data["duration"]),
            pitch=axes["pitch"],
            yaw=axes["yaw"],
            disturbance=dist,
            sensors=sensors,
            source=source,
            **kw,
        )
    except TypeError as exc:
        raise ScenarioError(str(exc)) from None
    return _validated(sc)


def _sensors(table) -> SensorConfig:
    _expect_table("sensors", table)
    allowed = {f.name for f in dataclasses.fields(SensorConfig)}
    _no_extra("sensors", table, allowed)
    kw = {}
    for k, v in table.items():
        if k in ("encoder_counts", "delay", "seed"):
            if isinstance(v, bool) or not isinstance(v, int):
                raise ScenarioError(f"sensors.{k} must be a whole number, got {v!r}")
            kw[k] = v
        elif k == "noise":
            if not isinstance(v, list) or len(v) != 2:
                raise ScenarioError(f"sensors.noise must be a list [pitch, yaw] of two numbers, got {v!r}")
            kw[k] = tuple(_num("sensors.noise", x) for x in v)
        elif k == "estimator":
            kw[k] = v
        else:
            kw[k] = _num(f"sensors.{k}", v)
    try:
        return SensorConfig(**kw)
    except SensorError as exc:
        raise ScenarioError(str(exc)) from None


def _expect_table(name, value):
    if not isinstance(value, dict):
        raise ScenarioError(f"{name} must be a table")


def _no_extra(name, table, allowed):
    extra = set(table) - set(allowed)
    if extra:
        raise ScenarioError(f"{name}: unknown field(s) {sorted(extra)}; allowed: {sorted(allowed)}")


def _num(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{name} must be a number, got {v!r}")
    return float(v)


def _build(cls, name: str, table: dict):
    _expect_table(name, table)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    _no_extra(name, table, fields)
    kw = {}
    for k, v in table.items():
        default = getattr(cls(), k)
        if isinstance(default, str):
            if not isinstance(v, str):
                raise ScenarioError(f"{name}.{k} must be a string, got {v!r}")
            kw[k] = v
        elif isinstance(default, tuple):
            if not isinstance(v, list) or len(v) != 2:
                raise ScenarioError(f"{name}.{k} must be a list [pitch, yaw] of two numbers, got {v!r}")
            kw[k] = tuple(_num(f"{name}.{k}", x) for x in v)
        else:
            kw[k] = _num(f"{name}.{k}", v)
    obj = cls(**kw)
    allowed = REFERENCE_TYPES if cls is AxisReference else DISTURBANCE_TYPES
    if obj.type not in allowed:
        raise ScenarioError(f"{name}.type must be one of {', '.join(allowed)}, got {obj.type!r}")
    if cls is AxisReference:
        if obj.type == "smooth_step" and not obj.rise > 0:
            raise ScenarioError(f"{name}.rise must be > 0 s, got {obj.rise}")
        if obj.type == "square" and not obj.period > 0:
            raise ScenarioError(f"{name}.period must be > 0 s, got {obj.period}")
        if obj.type == "file" and not obj.file:
            raise ScenarioError(f"{name}.file is required for type 'file'")
    return obj


def _validated(sc: Scenario) -> Scenario:
    fill = {}
    if sc.dt is None:
        fill["dt"] = model_timestep()
    if sc.Vp_max is None or sc.Vy_max is None:
        nominal = nominal_params()
        fill["Vp_max"] = nominal.Vp_max if sc.Vp_max is None else sc.Vp_max
        fill["Vy_max"] = nominal.Vy_max if sc.Vy_max is None else sc.Vy_max
    if sc.payload_position is None:
        fill["payload_position"] = nose_position()
    if fill:
        sc = dataclasses.replace(sc, **fill)
    if sc.plant not in PLANTS:
        raise ScenarioError(f"plant must be one of {', '.join(PLANTS)}, got {sc.plant!r}")
    for name in ("duration", "dt", "control_rate", "Vp_max", "Vy_max", "pitch_limit", "rate_limit"):
        v = getattr(sc, name)
        if not (math.isfinite(v) and v > 0):
            raise ScenarioError(f"{name} must be a finite number > 0, got {v}")
    if not (math.isfinite(sc.payload_mass) and sc.payload_mass >= 0):
        raise ScenarioError(f"payload.mass must be >= 0 kg, got {sc.payload_mass}")
    if not math.isfinite(sc.payload_position):
        raise ScenarioError(f"payload.position must be finite, got {sc.payload_position}")
    if not (math.isfinite(sc.motor_tau) and sc.motor_tau >= 0):
        raise ScenarioError(f"actuator.motor_tau must be >= 0 s, got {sc.motor_tau}")
    if len(sc.initial_state) != 4:
        raise ScenarioError(f"initial_state must be [theta, theta_dot, phi, phi_dot], got {list(sc.initial_state)}")
    ratio = 1.0 / (sc.control_rate * sc.dt)
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        raise ScenarioError(f"1/control_rate = {1 / sc.control_rate:g} s must be a whole multiple of dt = {sc.dt:g} s")
    if sc.n_ticks < 1:
        raise ScenarioError(f"duration {sc.duration} s is shorter than one control tick")
    if sc.disturbance.stop < sc.disturbance.start:
        raise ScenarioError("disturbance.stop must be >= disturbance.start")
    if sc.pitch.type == "file" or sc.yaw.type == "file":
        sc.reference(np.zeros(1))  # read the file now: a bad one fails at load time
    return sc
