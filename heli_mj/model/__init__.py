"""The rig family's model: MJCF loading and writing, parameter records, the analytic models and the
twin's kernels, the rotor callbacks.

* :mod:`heli_mj.model.analytic` — The thesis' Euler–Lagrange model of the 2-DOF helicopter, batched.
* :mod:`heli_mj.model.callbacks` — MuJoCo callbacks for a family member's rotors: the signed-square gain and the
  rotor inertia's torques.
* :mod:`heli_mj.model.kernels` — The family's analytic twin: compiled RK4 kernels of a member's equations of motion,
  batched.
* :mod:`heli_mj.model.linear` — The helicopter linearised from the MJCF, as a python-control state-space model.
* :mod:`heli_mj.model.mjcf` — A rig's MJCF loaded and compiled (``thrust`` and ``ideal`` modes), and the family's
  shipped members.
* :mod:`heli_mj.model.params` — A rig's parameters: the thesis record, the family's record, read from a compiled
  model and written back.
* :mod:`heli_mj.model.rigopt` — ``--rig NAME | --mjcf FILE``: which rig a command's model is, resolved in one place.

Every public name below imports from here (``from heli_mj.model import NAME``), its module
imported on first use.
"""

from heli_mj._lazy import exports

_EXPORTS = {
    "ACTUATORS": "heli_mj.model.params",
    "AnalyticModel": "heli_mj.model.analytic",
    "BEAM_BODY": "heli_mj.model.params",
    "HeliParams": "heli_mj.model.params",
    "LINEAR": "heli_mj.model.params",
    "MODES": "heli_mj.model.mjcf",
    "PITCH": "heli_mj.model.params",
    "P_BP": "heli_mj.model.analytic",
    "P_BY": "heli_mj.model.analytic",
    "P_JP": "heli_mj.model.analytic",
    "P_JY": "heli_mj.model.analytic",
    "P_KPP": "heli_mj.model.analytic",
    "P_KPY": "heli_mj.model.analytic",
    "P_KYP": "heli_mj.model.analytic",
    "P_KYY": "heli_mj.model.analytic",
    "P_MGL": "heli_mj.model.analytic",
    "P_ML2": "heli_mj.model.analytic",
    "P_N": "heli_mj.model.params",
    "P_VP": "heli_mj.model.analytic",
    "P_VY": "heli_mj.model.analytic",
    "RIGS": "heli_mj.model.mjcf",
    "RIG_SCENARIOS": "heli_mj.model.rigopt",
    "ROTOR_SITES": "heli_mj.model.params",
    "RigParams": "heli_mj.model.params",
    "RigTwin": "heli_mj.model.kernels",
    "SIGNED_SQUARE": "heli_mj.model.params",
    "YAW": "heli_mj.model.params",
    "YAW_BODY": "heli_mj.model.params",
    "accel_cs": "heli_mj.model.analytic",
    "accel_env": "heli_mj.model.analytic",
    "add_model_options": "heli_mj.model.rigopt",
    "apply_params": "heli_mj.model.params",
    "clip_volts": "heli_mj.model.analytic",
    "default_mjcf": "heli_mj.model.mjcf",
    "hover_volts": "heli_mj.model.linear",
    "install_signed_square": "heli_mj.model.callbacks",
    "linearize": "heli_mj.model.linear",
    "load_model": "heli_mj.model.mjcf",
    "load_rig": "heli_mj.model.mjcf",
    "load_spec": "heli_mj.model.mjcf",
    "mjcf_digest": "heli_mj.model.mjcf",
    "mjcf_dir": "heli_mj.model.mjcf",
    "model_ids": "heli_mj.model.params",
    "model_path": "heli_mj.model.rigopt",
    "model_record": "heli_mj.model.params",
    "model_timestep": "heli_mj.model.mjcf",
    "needs_callbacks": "heli_mj.model.callbacks",
    "needs_signed_square": "heli_mj.model.callbacks",
    "nominal_params": "heli_mj.model.mjcf",
    "nose_position": "heli_mj.model.mjcf",
    "param_writes": "heli_mj.model.params",
    "rig_label": "heli_mj.model.rigopt",
    "rig_mjcf": "heli_mj.model.mjcf",
    "rig_names": "heli_mj.model.rigopt",
    "rig_params": "heli_mj.model.params",
    "rk4_kernel": "heli_mj.model.analytic",
    "rk4_step": "heli_mj.model.analytic",
    "rk4_step_cs": "heli_mj.model.analytic",
    "rotor_states": "heli_mj.model.params",
    "scenario_of": "heli_mj.model.rigopt",
    "scene_mjcf": "heli_mj.model.mjcf",
    "state_matrices": "heli_mj.model.linear",
    "thesis_expressible": "heli_mj.model.mjcf",
    "torque_matrix": "heli_mj.model.params",
    "v_max": "heli_mj.model.params",
    "with_limits": "heli_mj.model.params",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())
