"""System identification: rig logs and their manifests, the identification pipeline, prediction on logs,
excitation design.

* :mod:`heli_mj.sysid.excite` — an excitation for a rig session (``heli-mj excite``): multisine references for a
  stabilising controller.
* :mod:`heli_mj.sysid.identify` — system identification of the thesis rig: calibrate the MJCF to a rig's logs
  (``heli-mj identify``); its parameterisation, ``ThesisRig``.
* :mod:`heli_mj.sysid.logs` — rig logs: the applied volts and the measured angles of one session, read from the
  files labs write.
* :mod:`heli_mj.sysid.manifest` — log manifests (``log.toml``): a rig log spread over several files, as labs write
  them.
* :mod:`heli_mj.sysid.member` — identification of a family member the thesis record cannot express (``heli-mj
  identify --rig aero``); its parameterisation, ``MemberRig``.
* :mod:`heli_mj.sysid.predict` — prediction on logs: how well a model foretells a rig's angles (``heli-mj predict``,
  MATLAB's ``compare``).
* :mod:`heli_mj.sysid.results` — what an identification returns and writes, for either kind of rig: the records,
  the calibrated MJCF, ``identify --out``'s files.
* :mod:`heli_mj.sysid.riglog` — the rig log record (``RigLog``) and the checks every reader's samples pass.

Every rig's identification runs one pipeline, whose stages the private modules hold: ``_windows`` (the logs cut
into windows), ``_replay`` (windows × parameter sets replayed on MuJoCo or the family's twin), ``_stages`` (the
logs' checks, the problem, the objective, the parameterisation's interface ``Rig`` and the pipeline
``fit_logs``), ``_solve`` (Gauss–Newton with the window states eliminated) and ``_uncertainty`` (intervals and
identifiability).

Every public name below imports from here (``from heli_mj.sysid import NAME``), its module
imported on first use.
"""

from heli_mj._lazy import exports

_EXPORTS = {
    "COLUMNS": "heli_mj.sysid.logs",
    "DEFAULT_PARAMS": "heli_mj.sysid.identify",
    "Excitation": "heli_mj.sysid.excite",
    "FADE": "heli_mj.sysid.excite",
    "FILTER_KINDS": "heli_mj.sysid.manifest",
    "FREE": "heli_mj.sysid.identify",
    "Identification": "heli_mj.sysid.results",
    "LowPass2": "heli_mj.sysid.manifest",
    "FIT_WINDOW": "heli_mj.sysid.member",
    "MAX_ITER": "heli_mj.sysid.member",
    "MAX_LOG": "heli_mj.sysid.member",
    "MEMBER_DEFAULT": "heli_mj.sysid.member",
    "MEMBER_FREE": "heli_mj.sysid.member",
    "MemberFit": "heli_mj.sysid.results",
    "PITCH_LIMIT": "heli_mj.sysid.excite",
    "PRIOR": "heli_mj.sysid.member",
    "Prediction": "heli_mj.sysid.predict",
    "REQUIRED": "heli_mj.sysid.logs",
    "ROUND_OFF": "heli_mj.sysid.member",
    "RigLog": "heli_mj.sysid.riglog",
    "SIGNALS": "heli_mj.sysid.manifest",
    "Status": "heli_mj.sysid.results",
    "WHY_FIXED": "heli_mj.sysid.member",
    "WINDOW": "heli_mj.sysid.predict",
    "WINDOW_STATES": "heli_mj.sysid.member",
    "ZERO_START": "heli_mj.sysid.member",
    "design": "heli_mj.sysid.excite",
    "finish_log": "heli_mj.sysid.riglog",
    "identified_xml": "heli_mj.sysid.results",
    "identify_member": "heli_mj.sysid.member",
    "member_xml": "heli_mj.sysid.results",
    "parse_columns": "heli_mj.sysid.logs",
    "predict_twin": "heli_mj.sysid.member",
    "predictions_json": "heli_mj.sysid.predict",
    "read_log": "heli_mj.sysid.logs",
    "read_manifest": "heli_mj.sysid.manifest",
    "scenario_toml": "heli_mj.sysid.excite",
    "structural_symmetries": "heli_mj.sysid.identify",
    "with_inertias": "heli_mj.sysid.member",
    "write": "heli_mj.sysid.excite",
    "write_log": "heli_mj.sysid.logs",
    "write_results": "heli_mj.sysid.results",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())
