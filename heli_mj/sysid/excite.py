"""An excitation for a rig session (``heli-mj excite``): multisine references for a stabilising controller.

Near level hover the beam is not open-loop stable: the gravity torque
``m·g·l·cos θ`` falls as the beam tilts either way, so a constant hover
voltage that is a few per cent off (and every real rig's is) sends the beam to
a stop within a second or two. The excitation is therefore **closed loop**:
the lab's own controller (in simulation: heli-mj's ``pid``, which knows only
the nominal model) tracks a reference that is a sum of sines on each axis,
and the log records the volts it applied — the voltage profile — and the
angles. ``heli-mj identify`` replays those volts window by window, so the
controller itself never enters the fit.

Design (:func:`design`): on each axis a multisine whose frequencies are whole
multiples of ``1/duration`` (so the profile is periodic and pitch and yaw are
exactly uncorrelated: they use disjoint harmonics), random phases from the seed
(the draw of lowest crest factor of 32), faded in and out over
:data:`FADE` seconds so it starts and ends level and at rest. Pitch spans
0.03–1.0 Hz, yaw 0.02–0.3 Hz; large yaw rates at non-zero pitch are what makes
``l_cm`` (hence the absolute scale of every inertia and torque constant)
identifiable through the centrifugal and Coriolis terms. The amplitudes are
then checked by simulating the nominal closed loop: they shrink until the
pitch stays within ``pitch_limit`` (default :data:`PITCH_LIMIT` = 0.5 rad,
29°, inside the mechanical stops of typical rigs, about ±40°) and the volts
within 95 % of the actuator limits.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heli_mj.errors import InputError

__all__ = ["Excitation", "FADE", "PITCH_LIMIT", "design", "scenario_toml", "write"]

PITCH_LIMIT = 0.5
"""Default largest |θ| on the nominal model, rad."""
FADE = 3.0
"""Fade-in and fade-out time, s."""
PITCH_BAND = (0.03, 1.0)  # Hz
YAW_BAND = (0.02, 0.35)  # Hz
PITCH_PEAK = 0.45  # rad, before the check shrinks it
YAW_PEAK = 1.4  # rad
MIN_PEAK = 0.01  # rad: a reference shrunk below this excites nothing (the check gives up)
VOLT_MARGIN = 0.95
RATE = 1000.0  # Hz, samples of the reference file (the scenarios' control rate)


@dataclass(frozen=True)
class Excitation:
    """A reference profile and what the nominal closed loop does with it.

    Attributes:
      t: sample times ``(n,)``, s.
      reference: ``(n, 2)`` ``[θ_d, φ_d]``, rad.
      volts: ``(n, 2)`` the volts the nominal closed loop applies, V.
      angles: ``(n, 2)`` its pitch and yaw, rad.
      pitch_peak, yaw_peak: the reference amplitudes after the check, rad.
      max_pitch: largest |θ| of the nominal closed loop, rad.
      max_volts: largest ``[|Vp|, |Vy|]``, V.
      pitch_limit: the safe range asked for, rad.
      controller: the controller of the check.
      seed: the seed of the phases.
    """

    t: np.ndarray
    reference: np.ndarray
    volts: np.ndarray
    angles: np.ndarray
    pitch_peak: float
    yaw_peak: float
    max_pitch: float
    max_volts: np.ndarray
    pitch_limit: float
    controller: str
    seed: int

    @property
    def duration(self) -> float:
        return float(self.t[-1] + (self.t[1] - self.t[0]))


def _multisine(t: np.ndarray, duration: float, harmonics, rng) -> np.ndarray:
    """Unit-peak multisine on the given harmonics of 1/duration, the best crest factor of 32 phase draws."""
    k = np.array(sorted(harmonics), dtype=float)
    f = k / duration
    best, best_cf = None, math.inf
    arg = 2 * np.pi * np.outer(t, f)
    sin, cos = np.sin(arg), np.cos(arg)  # sin(a + φ) = sin a·cos φ + cos a·sin φ: each draw is two products
    for _ in range(32):
        ph = rng.uniform(0, 2 * np.pi, k.size)
        y = sin @ np.cos(ph) + cos @ np.sin(ph)
        cf = np.abs(y).max() / np.sqrt(np.mean(y * y))
        if cf < best_cf:
            best, best_cf = y, cf
    return best / np.abs(best).max()


def _reference(duration: float, seed: int, pitch_peak: float, yaw_peak: float) -> tuple[np.ndarray, np.ndarray]:
    n = int(round(duration * RATE))
    t = np.arange(n) / RATE
    rng = np.random.default_rng(seed)
    k_lo_p, k_hi_p = max(1, math.ceil(PITCH_BAND[0] * duration)), max(2, math.floor(PITCH_BAND[1] * duration))
    k_lo_y, k_hi_y = max(1, math.ceil(YAW_BAND[0] * duration)), max(2, math.floor(YAW_BAND[1] * duration))
    # disjoint harmonics: pitch on even ones, yaw on odd ones (at most 16 lines per axis, spread log-uniformly)
    pitch_k = _lines(k_lo_p, k_hi_p, 0)
    yaw_k = _lines(k_lo_y, k_hi_y, 1)
    fade = np.clip(np.minimum(t, duration - t) / FADE, 0.0, 1.0)
    env = 0.5 - 0.5 * np.cos(np.pi * fade)
    p = pitch_peak * _multisine(t, duration, pitch_k, rng) * env
    y = yaw_peak * _multisine(t, duration, yaw_k, rng) * env
    return t, np.column_stack([p, y])


def _lines(lo: int, hi: int, parity: int) -> list[int]:
    cand = [k for k in range(lo, hi + 1) if k % 2 == parity] or [lo]
    if len(cand) <= 16:
        return cand
    want = np.geomspace(cand[0], cand[-1], 16)
    return sorted({min(cand, key=lambda c: abs(c - w)) for w in want})


def scenario_toml(csv_name: str, duration: float, name: str = "excite") -> str:
    """The scenario that replays the excitation in simulation (reference files relative to the TOML)."""
    from heli_mj.sim import scenario as S

    ref = S.AxisReference(type="file", file=csv_name)
    sc = S.Scenario(
        name=name,
        duration=duration,
        dt=0.001,
        control_rate=RATE,
        plant="thrust",
        reference=S.Reference(pitch=ref, yaw=ref),
        limits=S.Limits(pitch=math.pi / 2, rate=50.0),
    )
    head = (
        "# Identification excitation written by `heli-mj excite`: multisine pitch and yaw references\n"
        f"# (columns pitch, yaw of {csv_name}) for a stabilising controller. Replay it in simulation:\n"
        f"#   heli-mj run --scenario THIS.toml --controller pid --out sim && heli-mj identify sim\n"
    )
    return head + sc.to_toml()


def _csv_text(t, reference, volts) -> str:
    buf = io.StringIO()
    np.savetxt(
        buf,
        np.column_stack([t, reference, volts]),
        delimiter=",",
        fmt="%.9g",
        header="t,pitch,yaw,Vp,Vy",
        comments="",
    )
    return buf.getvalue()


def design(
    duration: float = 60.0,
    *,
    seed: int = 0,
    pitch_limit: float = PITCH_LIMIT,
    controller: str = "pid",
    mjcf: str | os.PathLike | None = None,
) -> Excitation:
    """Design the references and check them on the nominal closed loop (thrust plant; ``mjcf``: the rig's MJCF,
    default the shipped thesis rig).

    Raises:
      InputError: a duration shorter than the fades allow, a non-positive pitch
        limit, or references that cannot be made safe.
    """
    from heli_mj import controllers, mjlog
    from heli_mj.sim import runner
    from heli_mj.sim import scenario as S

    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration >= 4 * FADE):
        raise InputError(f"--duration must be at least {4 * FADE:g} s (fade in and out), got {duration!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"--seed must be a whole number >= 0, got {seed!r}")
    # the references, the closed-loop check (one run with its metrics) and the files: ~60 float64 a sample
    runner.check_memory(8.0 * 60 * duration * RATE, f"excite --duration {duration:g}", "shorten --duration")
    if not (isinstance(pitch_limit, (int, float)) and 0 < pitch_limit < math.pi / 2):
        raise InputError(f"--pitch-limit must be in (0, π/2) rad, got {pitch_limit!r}")
    pitch_peak = min(PITCH_PEAK, 0.9 * pitch_limit)
    yaw_peak = YAW_PEAK
    with tempfile.TemporaryDirectory(prefix="heli-mj-excite-") as tmp:
        csv_path = Path(tmp) / "excite.csv"
        for _ in range(12):
            if min(pitch_peak, yaw_peak) < MIN_PEAK:  # shrunk to nothing: no excitation this loop can follow
                break
            t, ref = _reference(duration, seed, pitch_peak, yaw_peak)
            csv_path.write_text(_csv_text(t, ref, np.zeros_like(ref)))
            sc = _scenario(csv_path, float(t.size / RATE))
            setup = S.resolve(sc, mjcf=mjcf)
            ctrl = controllers.make_controller(controller, scenario=setup)
            with mjlog.quiet():
                res = runner.run(setup, ctrl)
            v = res.volts[:, 0]
            q = res.state[:, 0, 0::2]
            vmax = setup.v_max
            max_pitch = float(np.nanmax(np.abs(q[:, 0]))) if np.all(np.isfinite(q)) else math.inf
            peak_v = np.abs(v).max(axis=0) if np.all(np.isfinite(v)) else np.full(2, math.inf)
            ok_p = max_pitch <= pitch_limit
            ok_v = bool(np.all(peak_v <= VOLT_MARGIN * vmax))
            if ok_p and ok_v and res.status[0].value == "ok":
                return Excitation(
                    t=t, reference=ref, volts=v.copy(), angles=q.copy(), pitch_peak=pitch_peak, yaw_peak=yaw_peak,
                    max_pitch=max_pitch, max_volts=peak_v, pitch_limit=float(pitch_limit), controller=controller,
                    seed=seed,
                )  # fmt: skip
            if not ok_p or res.status[0].value != "ok":
                pitch_peak *= 0.8 * (pitch_limit / max_pitch if math.isfinite(max_pitch) and max_pitch > 0 else 0.5)
            if not ok_v:
                over = peak_v / (VOLT_MARGIN * vmax)
                if over[1] > 1:
                    yaw_peak *= 0.85 / over[1]
                if over[0] > 1:
                    pitch_peak *= 0.85 / over[0]
    raise InputError(
        f"no safe excitation found for --pitch-limit {pitch_limit:g} rad with controller {controller!r}: "
        "raise the limit or choose another controller"
    )


def _scenario(csv_path: Path, duration: float):
    import tomllib

    from heli_mj.sim import scenario as S

    text = scenario_toml(csv_path.name, duration)
    toml_path = csv_path.with_suffix(".toml")
    toml_path.write_text(text)
    return S.from_dict(tomllib.loads(text), source=str(toml_path.resolve()))


def write(exc: Excitation, csv_path: str | os.PathLike) -> Path:
    """Write the profile ``FILE.csv`` (``t, pitch, yaw, Vp, Vy``) and its scenario ``FILE.toml``; returns the TOML."""
    from heli_mj.io import atomic_write_text

    out = Path(csv_path)
    if out.suffix.lower() != ".csv":
        raise InputError(f"--out must name a .csv file, got {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, _csv_text(exc.t, exc.reference, exc.volts))
    toml = out.with_suffix(".toml")
    atomic_write_text(toml, scenario_toml(out.name, exc.duration, name=out.stem))
    return toml
