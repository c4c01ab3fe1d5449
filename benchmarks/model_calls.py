"""How many times building one plant enters the modules that load a rig's MJCF and read its parameters.

``python benchmarks/model_calls.py [--rig thesis|aero]`` resolves ``thesis_sine`` on the rig and builds its
MuJoCo plant of one environment in a fresh process, counting with ``sys.setprofile`` every call into
the model wing (``heli_mj/model/mjcf.py``, ``params.py``, ``callbacks.py``, ``kernels.py``; on an older
checkout ``heli_mj/model.py``, ``heli_mj/rig.py``, ``heli_mj/params.py`` and ``heli_mj/mjcf.py``) made from
another file, by caller and function. Run it on an older checkout with
``PYTHONPATH=CHECKOUT python benchmarks/model_calls.py`` to compare.
"""

from __future__ import annotations

import collections
import sys

WATCH = (
    "heli_mj/model/mjcf.py",
    "heli_mj/model/params.py",
    "heli_mj/model/callbacks.py",
    "heli_mj/model/kernels.py",
    "heli_mj/model.py",
    "heli_mj/params.py",
    "heli_mj/mjcf.py",
    "heli_mj/rig.py",
)


def count(rig: str) -> tuple[collections.Counter, collections.Counter]:
    import mujoco  # noqa: F401  (imported before counting)

    try:
        import heli_mj.sim.plant  # noqa: F401
        from heli_mj.model.mjcf import rig_mjcf
        from heli_mj.sim.scenario import resolve
    except ImportError:  # a checkout from before the wings
        import heli_mj.plant  # noqa: F401
        from heli_mj.rig import rig_mjcf
        from heli_mj.scenario import resolve

    path = None if rig == "thesis" else str(rig_mjcf(rig))
    entries: collections.Counter = collections.Counter()
    pairs: collections.Counter = collections.Counter()

    def short(filename: str) -> str:
        return next((w.split("/")[-1] for w in WATCH if filename.endswith(w)), "")

    def profile(frame, event, arg):
        if event != "call":
            return
        callee = short(frame.f_code.co_filename)
        caller = short(frame.f_back.f_code.co_filename) if frame.f_back else ""
        if callee and callee != caller:
            entries[callee] += 1
            pairs[(caller or "elsewhere", callee, frame.f_code.co_name)] += 1

    sys.setprofile(profile)
    try:
        resolve("thesis_sine", mjcf=path).make_plant(1)
    finally:
        sys.setprofile(None)
    return entries, pairs


def main() -> None:
    from heli_mj.cli.parser import Parser

    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="thesis", choices=("thesis", "aero"))
    args = ap.parse_args()
    entries, pairs = count(args.rig)
    print(f"{args.rig}: calls into each module from another file: {dict(sorted(entries.items()))}")
    between = sum(v for (a, b, _), v in pairs.items() if {a, b} == {"params.py", "mjcf.py"})
    print(f"calls between params.py and mjcf.py: {between}")
    for (a, b, name), v in sorted(pairs.items()):
        print(f"  {a} -> {b}: {name} ×{v}")


if __name__ == "__main__":
    main()
