"""What a newcomer types: ``make demo`` in an empty folder, the Aero calibration as typed, and the figures the
pages quote from the real rig's benchmark.

The markers of every page's blocks and the ``run`` blocks are ``tests/test_docs.py``'s; the blocks marked
``<!-- run: demo -->`` (the README's ``make demo``, and the commands Getting started lists) and
``<!-- run: aero -->`` (the Quanser Aero tutorial) are run here.
"""

from __future__ import annotations

import json
import math
import re
import shlex
import subprocess

import pytest
from helpers import benchmark_module
from test_docs import BIN, ROOT, clone_root, commands, env, marked, run

AERO_PAGE = "docs/tutorials/aero.md"
"""The page holding the "Calibrating a Quanser Aero" passage (it was the README's)."""


def _demo_recipe() -> list[str]:
    """The commands of the Makefile's ``demo`` target, with ``$(BIN)/`` standing for this environment."""
    text = (ROOT / "Makefile").read_text()
    (recipe,) = re.findall(r"^demo:[^\n]*\n((?:\t[^\n]*\n)+)", text, flags=re.M)
    out = []
    for raw in recipe.splitlines():
        line = raw.strip().lstrip("@")
        if line.startswith("echo "):
            continue
        assert "$(" not in line.replace("$(BIN)/", ""), f"a Makefile variable this test cannot expand: {line}"
        out.append(line.replace("$(BIN)/", f"{BIN}/"))
    return out


def test_the_demo_blocks_are_make_demo_or_its_commands():
    """Every block marked ``run: demo`` is ``make demo`` or the Makefile's recipe as a user types it."""
    demo = marked("run", "sh", "demo")
    assert any(b.page == "README.md" for b in demo)
    recipe = [line.replace(f"{BIN}/", "") for line in _demo_recipe()]
    for b in demo:
        lines = commands(b.body)
        assert lines[0].split()[:2] == ["make", "demo"] or lines == recipe, (b.page, b.line, lines, recipe)


def test_make_demo_runs_in_an_empty_folder(tmp_path):
    """``make demo``'s commands, as the Makefile writes them, from an empty folder: what a fresh clone runs."""
    work = tmp_path / "clone"
    work.mkdir()
    environ = env(tmp_path / "home")
    recipe = _demo_recipe()
    assert any("compare" in c and "--rrd" in c for c in recipe)
    for command in recipe:
        done = run(command, work, environ)
        assert done.returncode == 0, (command, done.stderr[-2000:])
    demo = work / "results" / "demo"
    report = (demo / "report.md").read_text(encoding="utf-8")
    assert "fsmc" in report and "![" in report  # the metrics table and its figures
    for figure in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert (demo / figure).is_file(), figure
    rows = json.loads((demo / "comparison.json").read_text())
    assert [r["controller"] for r in rows] == ["smc", "sta", "fsmc"]
    verify = run(f"{BIN}/rerun rrd verify {demo / 'demo.rrd'}", work, environ)
    assert verify.returncode == 0, verify.stderr
    assert "1 file verified without error" in verify.stdout + verify.stderr  # it also exits 0 on no file at all
    assert sorted(p.name for p in work.iterdir()) == ["results"]  # nothing else in the working directory


def test_the_aero_commands_run_as_typed_on_generated_aero_sessions(tmp_path):
    """The "Calibrating a Quanser Aero" block (docs/tutorials/aero.md), line by line, in a clone's root holding
    sessions of a perturbed Aero (closed loops of the example PD through the rig's encoders and filter, as its
    lab logs them): the shell's globs expanded, every line exits 0, the calibration writes its model and the
    closed loop is the controller the sessions ran."""
    import glob

    from helpers import aero_closed_loop_log

    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.sysid.member import with_inertias
    from heli_mj.sysid.results import member_xml

    (block,) = marked("run", "sh", "aero")
    assert block.page == AERO_PAGE
    work, environ = clone_root(tmp_path), env(tmp_path / "home")
    base = rig_params(load_rig(rig_mjcf("aero")))
    truth = tmp_path / "truth.xml"  # the rig: heavier and with stronger rotors than the preset says
    truth.write_text(member_xml(with_inertias(base, Mpp=1.15 * base.Mpp, gain_p=1.1 * base.gain_p,
                                              By=0.8 * base.By), rig_mjcf("aero")), encoding="utf-8")  # fmt: skip
    pd = f"{ROOT / 'examples' / 'aero_double_integrator.py'}:PD"
    for name, seed, step in (("session1", 1, (0.4, 0.6)), ("train1", 2, (0.5, -0.5)), ("train2", 3, (0.3, 0.8)),
                             ("test1", 4, (0.45, 0.4))):  # fmt: skip
        aero_closed_loop_log(work / name, mjcf=truth, controller=pd, duration=3.0, step=step, noise=2e-4, seed=seed)
    for command in commands(block.body):
        argv = []
        for arg in shlex.split(command, comments=True):
            argv += sorted(glob.glob(arg, root_dir=work)) or [arg] if "*" in arg else [arg]
        done = subprocess.run(argv, cwd=work, env=environ, capture_output=True, text=True, timeout=300)
        assert done.returncode in (0, 1) if argv[1] == "identify" else done.returncode == 0, (command, done.stderr)
        assert "Traceback" not in done.stderr, (command, done.stderr[-2000:])
    assert (work / "calibrated" / "aero_identified.xml").is_file()
    report = (work / "calibrated" / "report.md").read_text(encoding="utf-8")
    assert report.startswith("# System identification: ")
    body = json.loads((work / "prediction" / "predict.json").read_text())
    assert len(body["logs"]) == 1 and all(v is not None for v in body["logs"][0]["window_rms"])
    closed = run(f"{BIN}/heli-mj predict --mjcf calibrated/aero_identified.xml test1/log.toml --controller {pd} "
                 "--encoder-counts 2048,4096 --json", work, environ)  # fmt: skip
    (entry,) = json.loads(closed.stdout)["logs"]
    assert max(entry["closed_loop"]["replay_volts_rms"]) < 1e-9  # the sessions' own controller


def _one_line(text: str) -> str:
    return " ".join(text.split())


def test_the_real_rig_figures_in_the_docs_are_the_committed_benchmark_result():
    """docs/identification.md ("A real rig") and the Aero tutorial (the "Calibrating a Quanser Aero" passage, once
    the README's) quote ``benchmarks/real_rig.json``: after a re-run of ``benchmarks/bench_real_rig.py`` every
    figure they give must be its, or this fails."""
    r = json.loads((ROOT / "benchmarks" / "real_rig.json").read_text(encoding="utf-8"))
    # the variants below (--params …) replayed every log as its manifest gives it: they are set beside the defaults'
    # run of that replay (bench_real_rig.py without --locked), and of the ripple study's (its folds without the ripple)
    m = json.loads((ROOT / "benchmarks" / "real_rig_manifests.json").read_text(encoding="utf-8"))
    rs_m = json.loads((ROOT / "benchmarks" / "ripple_study_manifests.json").read_text(encoding="utf-8"))
    assert r["settings"]["locked"] == ["pitch-impulse:yaw"] and not m["settings"].get("locked")
    assert rs_m["settings"].get("locked") is None and m["settings"]["ensemble"] == r["settings"]["ensemble"]
    docs = _one_line((ROOT / "docs" / "identification.md").read_text(encoding="utf-8"))
    aero = _one_line((ROOT / AERO_PAGE).read_text(encoding="utf-8"))

    def mrad(v: float) -> str:
        return f"{v * 1e3:.3g}"

    def span(values, scale: float, fmt: str) -> str:
        return f"{min(values) * scale:{fmt}}–{max(values) * scale:{fmt}}"

    s, q = r["summary"], r["ratios"]
    ours = [*s["window_rms"]["heli_mj"], *s["free_run_open_loop"]["heli_mj"]]
    theirs = [*s["window_rms"]["author"], *s["free_run_open_loop"]["author"]]
    ratios = [*q["window_rms"], *q["free_run_open_loop"]]
    assert "| heli-mj, calibrated without the log's experiment | " + " | ".join(f"{mrad(v)} mrad" for v in ours) in docs
    assert "| the thesis' model | " + " | ".join(f"{mrad(v)} mrad" for v in theirs) in docs
    goals = ("3×", "3×", "3×", "10×")
    assert "| ratio (goal) | " + " | ".join(f"{v:.2f}× ({g})" for v, g in zip(ratios, goals)) in docs
    met = r["goals"]
    assert ("No goal is met." in docs) == (not any(met[k] for k in ("window_rms_3x_both_axes", "free_run_pitch_3x",
                                                                   "free_run_yaw_10x")))  # fmt: skip
    assert f"come out {q['window_rms'][0]:.2f}× (pitch) and {q['window_rms'][1]:.2f}× (yaw) closer" in aero
    plants = r["closed_loop"]["plants"]
    gain = [a / b for a, b in zip(plants["author"]["rms"], plants["heli_mj"]["rms"])]
    assert f"own controller {gain[0]:.2f}× (pitch) and {gain[1]:.2f}× (yaw) closer" in aero
    assert f"free runs of the open-loop logs {q['free_run_open_loop'][0]:.2f}× and {q['free_run_open_loop'][1]:.2f}×" \
        in aero

    logs = {g["log"]: g for g in r["logs"]}
    impulse, pulse = logs["pitch-impulse"], logs["yaw-pulse"]
    pre = {k: g["preset"] for k, g in logs.items()}  # the uncalibrated member on the same windows, states, filter
    assert (f"impulse's windows {mrad(impulse['heli_mj']['window_rms'][0])} mrad against the preset's "
            f"{mrad(pre['pitch-impulse']['window_rms'][0])} and the thesis' model's "
            f"{mrad(impulse['author']['window_rms'][0])}, its free run {mrad(impulse['heli_mj']['free_run_rms'][0])} "
            f"against {mrad(pre['pitch-impulse']['free_run_rms'][0])} and "
            f"{mrad(impulse['author']['free_run_rms'][0])}; "
            f"the yaw pulse's windows {mrad(pulse['heli_mj']['window_rms'][1])} against "
            f"{mrad(pre['yaw-pulse']['window_rms'][1])} and {mrad(pulse['author']['window_rms'][1])}, its free run "
            f"{mrad(pulse['heli_mj']['free_run_rms'][1])} against {mrad(pre['yaw-pulse']['free_run_rms'][1])} and "
            f"{mrad(pulse['author']['free_run_rms'][1])}") in docs  # fmt: skip
    assert (f"free run ({mrad(pulse['heli_mj']['free_run_rms'][1])} mrad, the thesis' model "
            f"{mrad(pulse['author']['free_run_rms'][1])})") in docs  # fmt: skip
    worse = r["worse_than_preset"]  # where the preset predicts a left-out log better
    assert worse == ["closed-loop-added-mass/rft: closed loop θ", "closed-loop-nominal/cft: closed loop φ",
                     "closed-loop-nominal/pid: closed loop θ", "closed-loop-nominal/rft: closed loop θ",
                     "coupling-free-pitch: windows θ", "pitch-impulse: free run θ"]  # fmt: skip
    lost = [(logs[w.split(":")[0]]["closed_loop"], "θφ".index(w[-1])) for w in worse if "closed loop" in w]
    assert (f"but for the pitch impulse's free run ({mrad(impulse['heli_mj']['free_run_rms'][0])} mrad against the "
            f"preset's {mrad(pre['pitch-impulse']['free_run_rms'][0])}), `coupling-free-pitch`'s pitch windows and "
            f"{('one', 'two', 'three', 'four', 'five', 'six')[len(lost) - 1]} closed-loop figures" in docs
            and f"({span([c['heli_mj']['rms'][a] for c, a in lost], 1e3, '.3g')} mrad against the preset's "
            f"{span([c['preset']['rms'][a] for c, a in lost], 1e3, '.3g')})" in docs)  # fmt: skip
    closed = [g for g in r["logs"] if g["experiment"].startswith("closed-loop")]
    # every closed loop over an ensemble of starts (bench_real_rig.ENSEMBLE): the docs' spreads are its members'
    members = r["settings"]["ensemble"]
    assert members > 1 and all(g["closed_loop"][w]["ensemble"]["members"] == members for g in closed
                               for w in ("heli_mj", "preset", "author"))  # fmt: skip
    spread = {g["log"]: g["closed_loop"]["heli_mj"]["ensemble"]["rms"] for g in closed}
    width = {k: [hi - lo for lo, hi in zip(e["min"], e["max"])] for k, e in spread.items()}
    smooth_w = [w[0] for k, w in width.items() if k.rsplit("/", 1)[1] in ("pd", "pid", "cft")]
    robust_w = [w[0] for k, w in width.items() if k.rsplit("/", 1)[1] in ("rft", "srft")]
    assert (f"within {max(smooth_w) * 1e3:.2f} mrad of each other in pitch under the continuous laws (PD, PID, CFT), "
            f"and {span(robust_w, 1e3, '.3g')} mrad apart under the robust finite-time laws") in docs  # fmt: skip
    smooth_yaw = [w[1] for k, w in width.items() if k.rsplit("/", 1)[1] in ("pd", "pid", "cft")]
    assert (f"its starts come out within {max(smooth_w) * 1e3:.2f} mrad of each other in pitch, though its yaw, which "
            f"dithers over the counts at rest, still spreads by up to {max(smooth_yaw) * 1e3:.2f} mrad") in docs
    rft, srft = spread["closed-loop-nominal/rft"], spread["closed-loop-added-mass/srft"]
    assert (f"{members} such starts give the model calibrated without it a pitch trajectory RMS anywhere from "
            f"{mrad(rft['min'][0])} to {mrad(rft['max'][0])} mrad, and on the added-mass SRFT log a yaw RMS from "
            f"{mrad(srft['min'][1])} to {mrad(srft['max'][1])} mrad") in docs  # fmt: skip
    assert max(w[1] for k, w in width.items()) == srft["max"][1] - srft["min"][1]  # the widest of them
    assert f"the spread of its {members} starts ({mrad(rft['min'][1])}–{mrad(rft['max'][1])} mrad)" in docs
    # one run from the log's first state (member 0, --ensemble 1) loses where the ensemble does, and on one more
    first = {(g["log"], a): [g["closed_loop"][w]["ensemble"]["first"]["rms"][a] for w in ("heli_mj", "preset")]
             for g in closed for a in range(2)}  # fmt: skip
    lost_first = sorted(f"{k}: closed loop {'θφ'[a]}" for (k, a), (ours, pre) in first.items() if ours > pre)
    assert sorted(set(lost_first) - set(worse)) == ["closed-loop-nominal/rft: closed loop φ"]
    assert {w for w in worse if "closed loop" in w} <= set(lost_first)
    ours, pre = first[("closed-loop-nominal/rft", 1)]
    part = (ours - pre) / (rft["max"][1] - rft["min"][1])  # "a fifth": the nearest of these
    share = min(((1 / k, w) for k, w in ((10, "tenth"), (5, "fifth"), (4, "quarter"), (3, "third"), (2, "half"))),
                key=lambda x: abs(x[0] - part))  # fmt: skip
    assert (f"(`--ensemble 1`) also puts the nominal RFT's yaw on the preset's side ({mrad(ours)} against "
            f"{mrad(pre)} mrad), a difference a {share[1]} of the spread of its {members} starts") in docs  # fmt: skip
    assert 0 < part < 0.6
    pitch, yaw = ([g[who]["window_rms"][a] for g in closed] for who, a in (("heli_mj", 0), ("heli_mj", 1)))
    author_pitch, author_yaw = ([g["author"]["window_rms"][a] for g in closed] for a in (0, 1))
    assert (f"the windows are {span(pitch, 1e3, '.2g')} mrad in pitch against {span(author_pitch, 1e3, '.2g')} for "
            f"the thesis' model, {span(yaw, 1e3, '.2g')} in yaw against {span(author_yaw, 1e3, '.2g')}") in docs
    cl = ", ".join(f"{mrad(v)}" for v in plants["heli_mj"]["rms"]).replace(", ", " mrad in pitch and ", 1)
    assert f"trajectory RMS is {cl} in yaw, against" in docs
    # the rig against itself (benchmarks/rig_repeat.py), beside the model on the same logs
    rr = json.loads((ROOT / "benchmarks" / "rig_repeat.json").read_text(encoding="utf-8"))
    pd = next(p for p in rr["pairs"] if p["controller"] == "pd")
    assert (f"The PD's second run has a pitch IAE {-100 * pd['iae_diff'][0]:.1f} % below its first's, and rests "
            f"{1e3 * pd['rest_offset'][1][0]:.1f} mrad above the reference against {1e3 * pd['rest_offset'][0][0]:.1f}"
            ) in docs and pd["iae_diff"][0] < 0 < pd["rest_offset"][1][0]  # fmt: skip
    twice = [name for p in rr["pairs"] for name in p["logs"]]
    n_twice = sum(logs[k]["samples"] for k in twice)
    model_twice = [math.sqrt(sum(logs[k]["samples"] * logs[k]["closed_loop"]["heli_mj"]["rms"][a] ** 2
                                 for k in twice) / n_twice) for a in range(2)]  # fmt: skip
    between = rr["rms_between_pooled"]
    assert rr["beside"]["commit"] == r["commit"]  # rig_repeat --beside ran on this very result
    assert rr["beside"]["rms_pooled"] == pytest.approx(model_twice, rel=1e-12)
    words = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")
    assert (f"Pooled over the {words[len(rr['pairs'])]} controllers that ran twice, the two runs' trajectories are "
            f"{mrad(between[0])} mrad apart in pitch and {mrad(between[1])} in yaw. On the same {words[len(twice)]} "
            f"logs, the calibrated model is {mrad(model_twice[0])} and {mrad(model_twice[1])} mrad from each "
            "run") in docs  # fmt: skip
    assert f"and its yaw {model_twice[1] / between[1]:.2f}× as far" in docs
    assert abs(model_twice[0] / between[0] - 1) < 0.05  # "as closely as the rig's other run does"
    worst = plants["heli_mj"]["iae_worst"]
    assert f"within {100 * worst[0]:.0f} % of the rig's in pitch and {100 * worst[1]:.0f} % in yaw on every log" in docs
    # the folds' fits alone, without the ripple (the ripple study's folds are the benchmark's: bit for bit)
    rs = json.loads((ROOT / "benchmarks" / "ripple_study.json").read_text(encoding="utf-8"))
    calm = {k: v for f in rs["folds"] for k, v in f["left_out"]["fit"]["logs"].items()}
    n = {g["log"]: g["samples"] for g in closed}
    calm_rms = [math.sqrt(sum(n[k] * v["rms"][a] ** 2 for k, v in calm.items()) / sum(n[k] for k in calm))
                for a in range(2)]  # fmt: skip
    calm_iae = [max(abs(v["iae"][a]) for v in calm.values()) for a in range(2)]
    calm_m = {k: v for f in rs_m["folds"] for k, v in f["left_out"]["fit"]["logs"].items()}  # the manifests' replay
    calm_rms_m = [math.sqrt(sum(n[k] * v["rms"][a] ** 2 for k, v in calm_m.items()) / sum(n[k] for k in calm_m))
                  for a in range(2)]  # fmt: skip
    assert (f"Without the ripple (the folds' fits alone, `benchmarks/ripple_study.md`) the loops came out "
            f"{mrad(calm_rms[0])} / {mrad(calm_rms[1])} mrad, worst IAE {100 * calm_iae[0]:.0f} % / "
            f"{100 * calm_iae[1]:.0f} %") in docs  # fmt: skip
    chosen = {f["held_out"]: f["ripple"] for f in r["folds"]}
    for held, f in ((f["held_out"], f) for f in rs["folds"]):  # the benchmark's folds chose as the study's did
        assert [v / 1e-5 for v in chosen[held]["ripple"]] == pytest.approx(f["chosen"], rel=1e-12), held

    # at rest on the reference (bench_real_rig.settled): the rig works on, the model's continuous laws stick
    settle = re.search(r"From (\S+) s after the reference's last step", (ROOT / "benchmarks" / "real_rig.md").read_text(
        encoding="utf-8"))  # fmt: skip
    assert settle and f"(from {settle.group(1)} s after the step" in docs
    sd = {g["log"]: g["closed_loop"]["settled_volts_sd"] for g in closed}
    mean = {g["log"]: g["closed_loop"]["settled_volts_mean"] for g in closed}
    law = {k: k.rsplit("/", 1)[1] for k in sd}  # the log's own controller
    smooth_laws, robust_laws = {"pd", "pid", "cft"}, {"rft", "srft"}

    def volts(table, plant, axis, laws):
        return [v[plant][axis] for k, v in table.items() if law[k] in laws]

    rig = [[v["rig"][a] for v in sd.values()] for a in range(2)]
    assert f"by {span(rig[0], 1, '.2f')} V (Vp) and {span(rig[1], 1, '.2f')} V (Vy)" in docs
    smooth = volts(sd, "heli_mj", 0, smooth_laws)  # Vp
    robust, robust_rig = volts(sd, "heli_mj", 0, robust_laws), volts(sd, "rig", 0, robust_laws)
    assert f"pitch volts vary by {span(smooth, 1, '.2f')} V" in docs
    assert f"hunts harder than the rig, {span(robust, 1, '.2f')} V against {span(robust_rig, 1, '.2f')}" in docs
    less = sum(v["heli_mj"][0] < v["rig"][0] for k, v in sd.items() if law[k] in smooth_laws)
    assert f"less than the rig's on {less} logs of {len(smooth)}" in docs and 2 * less > len(smooth)
    assert min(robust) > max(robust_rig)
    # where they come to rest (bench_real_rig.volts_mean): the preset's one pair, the rig's two, the model's
    every, pid = set(law.values()), {"pid"}
    others = every - pid
    def mean_span(plant, axis, laws):
        return span(volts(mean, plant, axis, laws), 1, ".2f")

    assert f"(Vp {mean_span('preset', 0, every)} V, Vy {mean_span('preset', 1, every)} V)" in docs
    assert (f"under the PID Vp {mean_span('rig', 0, pid)} V and Vy {mean_span('rig', 1, pid)} V, under every other "
            f"law {mean_span('rig', 0, others)} V and {mean_span('rig', 1, others)} V") in docs  # fmt: skip
    near = max(abs(v["heli_mj"][a] - v["rig"][a]) for k, v in mean.items() if law[k] in smooth_laws for a in (0, 1))
    assert f"Its PD, PID and CFT rest where the rig's do, within {near:.2f} V" in docs
    up = [v["heli_mj"][0] - v["rig"][0] for k, v in mean.items() if law[k] in robust_laws]
    down = [v["rig"][1] - v["heli_mj"][1] for k, v in mean.items() if law[k] in robust_laws]
    assert (f"rest at Vp {mean_span('heli_mj', 0, robust_laws)} V and Vy {mean_span('heli_mj', 1, robust_laws)} V: "
            f"{span(up, 1, '.2f')} V above the rig's pitch volts and {span(down, 1, '.2f')} V below its yaw "
            "volts") in docs  # fmt: skip
    assert max(volts(mean, "rig", 1, pid)) < min(volts(mean, "rig", 1, others)) and min(up) > 0 and min(down) > 0
    # "it predicts the nominal RFT's loop worse than the preset does"
    assert "and it predicts the nominal RFT's loop worse than the preset does" in docs
    assert any(w.startswith("closed-loop-nominal/rft: closed loop") for w in r["worse_than_preset"])

    # a shake the model lacks (benchmarks/dither_study.py): in-sample, the closed loops with a sine torque added
    shake = json.loads((ROOT / "benchmarks" / "dither_study.json").read_text(encoding="utf-8"))
    rows = {tuple(x["amplitude_mNm"]): x for x in shake["rows"]}
    none, some, more = rows[(0.0, 0.0)], rows[(3.0, 3.0)], rows[(5.0, 3.0)]
    assert (f"takes the pooled trajectory RMS from {mrad(none['pooled_rms'][0])} / {mrad(none['pooled_rms'][1])} to "
            f"{mrad(some['pooled_rms'][0])} / {mrad(some['pooled_rms'][1])} mrad and the worst IAE from "
            f"{100 * none['iae_worst'][0]:.0f} % / {100 * none['iae_worst'][1]:.0f} % to "
            f"{100 * some['iae_worst'][0]:.0f} % / {100 * some['iae_worst'][1]:.0f} %") in docs  # fmt: skip
    lo, hi = some["smooth_settled_vp_sd"]
    rig_smooth, rig_robust = shake["rig_settled_vp_sd"]["smooth"], shake["rig_settled_vp_sd"]["robust"]
    assert (f"pitch volts at rest then vary by {lo:.2f}–{hi:.2f} V, the rig's order "
            f"({rig_smooth[0]:.2f}–{rig_smooth[1]:.2f})") in docs  # fmt: skip
    rlo, rhi = some["robust_settled_vp_sd"]
    assert (f"still hunt harder than the rig ({rlo:.2f}–{rhi:.2f} V against "
            f"{rig_robust[0]:.2f}–{rig_robust[1]:.2f})") in docs and rlo > rig_robust[1]  # fmt: skip
    assert f"({shake['settings']['frequency_rad_s']:g} rad/s in pitch)" in docs and "3 mN·m on both axes" in docs
    assert f"that model is further off than the folds above in pitch ({mrad(none['pooled_rms'][0])} / " in docs
    assert none["pooled_rms"][0] > plants["heli_mj"]["rms"][0]
    assert f"(5 / 3 mN·m: {mrad(more['pooled_rms'][0])} / {mrad(more['pooled_rms'][1])} mrad)" in docs
    assert more["pooled_rms"][0] < some["pooled_rms"][0] and more["pooled_rms"][1] > some["pooled_rms"][1]

    # the shake judged left out: each experiment's loops choose it, the other's judge it
    sf = {f["held_out"]: f for f in shake["folds"]}
    nom, add = sf["closed-loop-nominal"], sf["closed-loop-added-mass"]
    for f in (nom, add):
        assert all(a < b for a, b in zip(f["left_out"]["chosen"]["pooled_rms"], f["left_out"]["fit"]["pooled_rms"]))
    ch, fit = nom["left_out"]["chosen"], nom["left_out"]["fit"]
    assert (f"the added-mass loops choose {nom['chosen'][0]:g} / {nom['chosen'][1]:g} mN·m, and with it the left-out "
            f"nominal loops come out {mrad(ch['pooled_rms'][0])} / {mrad(ch['pooled_rms'][1])} mrad against "
            f"{mrad(fit['pooled_rms'][0])} / {mrad(fit['pooled_rms'][1])}") in docs  # fmt: skip
    ch, fit = add["left_out"]["chosen"], add["left_out"]["fit"]
    assert (f"the nominal loops choose {add['chosen'][0]:g} / {add['chosen'][1]:g} mN·m, and the left-out added-mass "
            f"loops come out {mrad(ch['pooled_rms'][0])} / {mrad(ch['pooled_rms'][1])} against "
            f"{mrad(fit['pooled_rms'][0])} / {mrad(fit['pooled_rms'][1])}") in docs  # fmt: skip

    # the rotors' torque ripple (benchmarks/ripple_study.py): judged left out, then aero.xml's on every closed loop
    flat = " ".join(docs.split())
    rf = {f["held_out"]: f for f in rs["folds"]}
    def judged(f, unit: str) -> str:
        ch, fit = f["left_out"]["chosen"], f["left_out"]["fit"]
        assert math.prod(ch["pooled_rms"]) < math.prod(fit["pooled_rms"]), f["held_out"]  # the study's score
        return (f"come out {mrad(ch['pooled_rms'][0])} / {mrad(ch['pooled_rms'][1])}{unit} against "
                f"{mrad(fit['pooled_rms'][0])} / {mrad(fit['pooled_rms'][1])}, worst IAE "
                f"{100 * ch['iae_worst'][0]:.0f} % / {100 * ch['iae_worst'][1]:.0f} % against "
                f"{100 * fit['iae_worst'][0]:.0f} % / {100 * fit['iae_worst'][1]:.0f} %")

    n_f, a_f = rf["closed-loop-nominal"], rf["closed-loop-added-mass"]
    assert (f"The added-mass loops choose {n_f['chosen'][0]:g} / {n_f['chosen'][1]:g}, and the left-out nominal loops "
            f"{judged(n_f, ' mrad')}; the nominal loops choose {a_f['chosen'][0]:g} / {a_f['chosen'][1]:g}, and the "
            f"left-out added-mass loops {judged(a_f, '')}.") in flat  # fmt: skip
    rw, every = rs["windows"], rs["every_log"]
    before, after = (f"{mrad(rw[k][0])} / {mrad(rw[k][1])}" for k in ("none", "chosen"))
    assert (f"leaves the 1-s windows pooled over every log at {after} mrad" if before == after else
            f"moves the 1-s windows pooled over every log from {before} to {after} mrad") in flat  # fmt: skip
    eg = {tuple(g["ripple"]): g["pooled_rms"] for g in every["grid"]}
    best, none = eg[tuple(every["chosen"])], eg[(0.0, 0.0)]
    assert (f"every closed loop chooses {every['chosen'][0]:g} / {every['chosen'][1]:g} (pooled {mrad(best[0])} / "
            f"{mrad(best[1])} mrad against {mrad(none[0])} / {mrad(none[1])} without") in flat  # fmt: skip
    assert f"from a grid of {len(every['grid'])} pairs" in flat
    # "a larger main-rotor ripple, 4e-5 or 5e-5, scores worse … on both folds' loops and on every loop together"
    assert "A larger main-rotor ripple, 4e-5 or 5e-5, scores worse (the geometric mean of the pooled" in flat
    for grid, chosen in [(f["grid"], f["chosen"]) for f in rs["folds"]] + [(every["grid"], every["chosen"])]:
        best = min(g["score"] for g in grid)
        assert chosen[0] < 4 and all(g["score"] > best for g in grid if g["ripple"][0] >= 4)

    # the rig against itself (bench_real_rig.rig_repeats): two runs of one controller, and the model beside them
    reps = r["closed_loop"]["repeats"]
    assert len(reps) == 4
    rms = [[p["rms"][a] for p in reps] for a in range(2)]
    assert (f"differ by {span(rms[0], 1e3, '.3g')} mrad RMS in pitch and {span(rms[1], 1e3, '.3g')} in yaw") in docs
    pd_pair = next(p for p in reps if p["controller"] == "pd")
    a, b = sorted(x[0] for x in pd_pair["iae"])
    assert f"PD's pitch IAEs are {a:.3f} and {b:.3f} rad·s" in docs
    assert f"{pd_pair['floor_rms'][0] * 1e3:.3g} mrad and {100 * pd_pair['floor_iae'][0]:.0f} % for the PD's" in docs
    model = {g["log"]: g["closed_loop"]["heli_mj"] for g in closed}
    ratio = [[max(model[k]["rms"][ax] for k in p["logs"]) / p["floor_rms"][ax] for p in reps] for ax in range(2)]
    assert (f"worse figure on a pair is {span(ratio[0], 1, '.2g')}× that floor in pitch and "
            f"{span(ratio[1], 1, '.2g')}× in yaw") in docs  # fmt: skip
    assert "goals on these logs (the PD within 6 mrad, every IAE within ±15 %) lie above these floors" in docs
    assert f"even a model of that average is {pd_pair['noise_rms'][0] * 1e3:.3g} mrad from each PD run" in docs
    assert max(p["floor_rms"][ax] for p in reps if p["controller"] == "pd" for ax in range(2)) < 6e-3
    assert max(p["floor_iae"][ax] for p in reps for ax in range(2)) < 0.15

    # Jy freed beside the defaults (bench_real_rig.py --params +Jy): worse on the left-out logs, so it stays held
    jy = json.loads((ROOT / "benchmarks" / "real_rig_jy.json").read_text(encoding="utf-8"))
    from heli_mj.sysid.member import MEMBER_DEFAULT

    assert jy["settings"]["params"] == [*MEMBER_DEFAULT, "Jy"] and "Jy" not in MEMBER_DEFAULT
    j_cl, j_free = jy["closed_loop"]["plants"]["heli_mj"]["rms"], jy["summary"]["free_run_open_loop"]["heli_mj"]
    o_free = m["summary"]["free_run_open_loop"]["heli_mj"]
    assert (f"closed loops {mrad(j_cl[0])} / {mrad(j_cl[1])} mrad against {mrad(calm_rms_m[0])} / "
            f"{mrad(calm_rms_m[1])} (the defaults without the ripple), free runs {mrad(j_free[0])} / "
            f"{mrad(j_free[1])} against {mrad(o_free[0])} / {mrad(o_free[1])}") in docs  # fmt: skip
    assert all(a > b for a, b in zip([*j_cl, *j_free], [*calm_rms_m, *o_free]))
    locked = [next(g for g in x["logs"] if g["log"] == "coupling-locked-pitch")["heli_mj"]["window_rms"][1]
              for x in (jy, m)]  # fmt: skip
    assert f"yaw windows improve ({mrad(locked[0])} mrad against {mrad(locked[1])})" in docs and locked[0] < locked[1]

    # the beam's principal axes freed beside the defaults (bench_real_rig.py --params +tilt): held by default
    tl = json.loads((ROOT / "benchmarks" / "real_rig_tilt.json").read_text(encoding="utf-8"))
    assert tl["settings"]["params"] == [*MEMBER_DEFAULT, "tilt"] and "tilt" not in MEMBER_DEFAULT
    kept = [f["params"]["tilt"] for f in tl["folds"] if f["held_out"] != "coupling-free-pitch"]
    lone = next(f["params"]["tilt"] for f in tl["folds"] if f["held_out"] == "coupling-free-pitch")
    assert f"agree on it ({span(kept, 1, '.3f')} rad)" in docs
    assert f"takes {lone:.3f} rad from the closed loops".replace("-", "−") in docs
    assert lone < 0 < min(kept)
    ta = tl["fit_all"]
    assert (f"ends {ta['status']} in {ta['iterations']} iterations ({ta['seconds']:.1f} s) with a residual of "
            f"{mrad(ta['fit_rms'][0])} / {mrad(ta['fit_rms'][1])} mrad") in docs  # fmt: skip
    cfp = [next(g for g in x["logs"] if g["log"] == "coupling-free-pitch")["heli_mj"]["window_rms"] for x in (tl, m)]
    assert (f"far worse (windows {mrad(cfp[0][0])} / {mrad(cfp[0][1])} mrad against {mrad(cfp[1][0])} / "
            f"{mrad(cfp[1][1])} with the defaults)") in docs  # fmt: skip
    t_cl = tl["closed_loop"]["plants"]["heli_mj"]["rms"]
    assert (f"closed loops come out {mrad(t_cl[0])} / {mrad(t_cl[1])} mrad against {mrad(calm_rms_m[0])} / "
            f"{mrad(calm_rms_m[1])} (without the ripple)") in docs  # fmt: skip

    # a damping that grows with the rotors' speed (benchmarks/inflow_study.py): the windows leave it where it starts
    st = json.loads((ROOT / "benchmarks" / "inflow_study.json").read_text(encoding="utf-8"))
    from heli_mj.sysid.member import ZERO_START

    fr = st["freed"]["params"]
    assert all(q["start"] == ZERO_START[n] == 1e-3 and q["weakly_determined"] for n, q in fr.items())
    moved = max(abs(q["value"] / q["start"] - 1) for q in fr.values())
    assert f"stay within {100 * moved:.0f} % of where they start (1e-3 N·s/m per V), weakly determined" in docs
    locked = benchmark_module("bench_real_rig").locked_words(st["settings"])  # as the study ran
    assert f"`python benchmarks/inflow_study.py --data DIR{locked}` (`benchmarks/inflow_study.md`)" in docs
    assert all(math.log10(q["ci95"][1] / q["ci95"][0]) >= 10 for q in fr.values())  # "ten decades wide"
    rows = {h["level"]: h for h in st["held"]}
    pull = next(f for f in json.loads((ROOT / "benchmarks" / "friction_pull.json").read_text(
        encoding="utf-8"))["fits"] if f["set"] == "whole")  # fmt: skip
    none, most = rows[0.0], rows[max(rows)]
    assert none["Fp"] == pytest.approx(pull["Fp"], rel=1e-9)  # the level 0 is friction_pull's fit, whole
    assert none["impulse_free_run"] == pytest.approx(pull["impulse_free_run"], rel=1e-9)
    assert f"from 0 to {max(rows):g} N·s/m per V" in docs
    assert f"the largest adds {1e3 * most['pitch_damping_per_volt']:.3g}e-3 N·m·s of pitch damping per volt" in docs
    assert f"against the fits' viscous {span([h['Bp'] for h in rows.values()], 1e3, '.3g')}e-3" in docs
    assert f"pitch friction from {1e3 * none['Fp']:.3g} down to {1e3 * most['Fp']:.3g} mN·m" in docs
    some = [h for lv, h in rows.items() if lv > 0]
    assert (f"free run comes out {span([h['impulse_free_run'] for h in some], 1e3, '.3g')} mrad against "
            f"{mrad(none['impulse_free_run'])} without it (its windows "
            f"{span([h['impulse_windows'] for h in some], 1e3, '.3g')} against "
            f"{mrad(none['impulse_windows'])})") in docs  # fmt: skip
    assert (f"yaw residual grows to {mrad(most['residual'][1])} mrad against {mrad(none['residual'][1])} at the "
            "largest") in docs  # fmt: skip
    best, worst = (f(h["impulse_free_run"] for h in some) / none["impulse_free_run"] for f in (min, max))
    assert (f"at best {100 * (1 - best):.0f} % better, and {100 * (worst - 1):.0f} % worse at the largest" if best < 1
            else f"worse at every level, {100 * (worst - 1):.0f} % worse at the largest") in docs  # fmt: skip
    assert most["impulse_free_run"] == max(h["impulse_free_run"] for h in some) and best > 0.95

    # Jy and tilt freed together (bench_real_rig.py --params +Jy,tilt): every kind of left-out log worse, both held
    jt = json.loads((ROOT / "benchmarks" / "real_rig_jytilt.json").read_text(encoding="utf-8"))
    assert jt["settings"]["params"] == [*MEMBER_DEFAULT, "Jy", "tilt"]
    assert jt["settings"]["ensemble"] == m["settings"]["ensemble"]  # judged as the defaults are
    keep = [f["params"] for f in jt["folds"] if f["held_out"] != "coupling-free-pitch"]
    lone = next(f["params"] for f in jt["folds"] if f["held_out"] == "coupling-free-pitch")
    jys = [p["Jy"] * 1e3 for p in keep]
    assert f"(Jy {span(jys, 1, '.3g')}e-3 kg·m²" in docs
    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params

    base_jy = rig_params(load_rig(rig_mjcf("aero"))).Jy
    assert f"{span([j * 1e-3 / base_jy for j in jys], 1, '.2g')}× the preset's" in docs
    assert f"tilt {span([p['tilt'] for p in keep], 1, '.3f')} rad" in docs
    assert f"takes the tilt the wrong way again ({lone['tilt']:.3f} rad)".replace("-", "−") in docs
    assert f"(Mpp {span([p['Mpp'] for p in keep], 1, '.3g')} in those folds" in docs
    dflt = [f["params"]["Mpp"] for f in m["folds"] if f["held_out"] != "coupling-free-pitch"]
    assert f"{span(dflt, 1, '.3g')} with the defaults" in docs
    ja, ra = jt["fit_all"]["fit_rms"], m["fit_all"]["fit_rms"]
    assert (f"residual of {mrad(ja[0])} / {mrad(ja[1])} mrad against {mrad(ra[0])} / {mrad(ra[1])}"
            in docs)  # fmt: skip
    jcl, rcl = jt["closed_loop"]["plants"]["heli_mj"]["rms"], m["closed_loop"]["plants"]["heli_mj"]["rms"]
    jw, rw = jt["summary"]["window_rms"]["heli_mj"], m["summary"]["window_rms"]["heli_mj"]
    jf, rf = jt["summary"]["free_run_open_loop"]["heli_mj"], m["summary"]["free_run_open_loop"]["heli_mj"]
    assert (f"closed loops {mrad(jcl[0])} / {mrad(jcl[1])} mrad against {mrad(rcl[0])} / {mrad(rcl[1])}, the windows "
            f"pooled {mrad(jw[0])} / {mrad(jw[1])} against {mrad(rw[0])} / {mrad(rw[1])}, the free runs "
            f"{mrad(jf[0])} / {mrad(jf[1])} against {mrad(rf[0])} / {mrad(rf[1])}") in docs
    assert all(a > b for a, b in zip([*jcl, *jw, *jf], [*rcl, *rw, *rf]))  # worse on every count
    jc = next(g for g in jt["logs"] if g["log"] == "coupling-free-pitch")["heli_mj"]["window_rms"]
    assert f"far worse ({mrad(jc[0])} / {mrad(jc[1])} mrad)" in docs

    # a friction that creeps (benchmarks/creep_study.py): chosen by one experiment's closed loops, judged on the other
    cs = {f["held_out"]: f for f in json.loads((ROOT / "benchmarks" / "creep_study.json").read_text(
        encoding="utf-8"))["folds"]}  # fmt: skip
    nominal, added = cs["closed-loop-nominal"], cs["closed-loop-added-mass"]
    wins = json.loads((ROOT / "benchmarks" / "creep_study.json").read_text(encoding="utf-8"))["windows"]
    assert wins["weakly_determined"] == ["creep_p", "creep_y"] and "both stay within 3 % of where they start" in docs
    assert all(abs(e / s - 1) < 0.03 for e, s in zip(wins["end"], wins["start"]))
    assert nominal["chosen"][1] == "fit" and f"choose a pitch creep of {nominal['chosen'][0]:g} N·m·s" in docs
    lo = {k: v["pooled_rms"] for k, v in nominal["left_out"].items()}
    assert (f"left-out nominal loops come out {mrad(lo['chosen'][0])} / {mrad(lo['chosen'][1])} mrad (pooled pitch / "
            f"yaw) against {mrad(lo['fit'][0])} / {mrad(lo['fit'][1])}") in docs  # fmt: skip
    assert all(a < b for a, b in zip(lo["chosen"], lo["fit"]))
    for fold in cs.values():  # the study's folds are the benchmark's (the ripple study's, without the ripple)
        for log, one in fold["left_out"]["fit"]["logs"].items():
            assert one["rms"] == pytest.approx(calm_m[log]["rms"], rel=1e-9), log
    assert added["chosen"] == ["fit", "fit"]
    kept = added["left_out"]["fit"]["pooled_rms"]
    assert f"left-out added-mass loops stay at {mrad(kept[0])} / {mrad(kept[1])}" in docs
    grid = {tuple(g["creep"]): g["pooled_rms"] for g in added["grid"]}
    stick, soft = grid[("fit", "fit")], grid[(0.1, "fit")]
    assert (f"({mrad(stick[0])} / {mrad(stick[1])} mrad sticking, {mrad(soft[0])} / {mrad(soft[1])} at 0.1 "
            "N·m·s)") in docs and soft[0] < stick[0] and soft[1] > 2 * stick[1]  # fmt: skip

    folds = {f["held_out"]: f["params"] for f in r["folds"]}
    bp, fp = ([p[n] for p in folds.values()] for n in ("Bp", "Fp"))
    assert (f"pitch damping comes out at {span(bp, 1e3, '.1f')}e-3 N·m·s "
            f"({folds['pitch-impulse']['Bp'] * 1e3:.1f}e-3 in the fold without the impulse) beside Coulomb friction "
            f"of {span(fp, 1e3, '.1f')} mN·m") in docs  # fmt: skip
    by, fy = ([p[n] for p in folds.values()] for n in ("By", "Fy"))
    assert f"The folds take {span(by, 1e3, '.1f')}e-3 N·m·s of viscous and {span(fy, 1e3, '.1f')} mN·m" in docs
    fa = r["fit_all"]
    assert f"took {fa['seconds']:.1f} s (goal 60 s), {fa['iterations']} iterations, and ended {fa['status']}" in docs
    assert (f"the benchmark's took {m['fit_all']['iterations']} iterations ({m['fit_all']['seconds']:.1f} s, "
            "`benchmarks/real_rig_manifests.md`)") in docs  # fmt: skip
    assert (f"with a residual of {fa['fit_rms'][0] * 1e3:.3g} (pitch) and {fa['fit_rms'][1] * 1e3:.3g} (yaw) "
            "mrad") in docs  # fmt: skip
    free = json.loads((ROOT / "benchmarks" / "real_rig_free_states.json").read_text(encoding="utf-8"))
    assert free["settings"]["window_states"] == "free"
    fr = ", ".join(mrad(v) for v in free["closed_loop"]["plants"]["heli_mj"]["rms"]).replace(", ", " / ")
    study = json.loads((ROOT / "benchmarks" / "fit_window.json").read_text(encoding="utf-8"))
    one = next(x for x in study["rows"] if x["fit_window_s"] == free["settings"]["fit_window_s"] == 1.0)
    held = " / ".join(f"{one['errors_mrad'][k]:.3g}" for k in ("closed loop θ", "closed loop φ"))
    assert f"closed loops to {fr} mrad (held, 1-s windows: {held})" in docs
    # the window study (benchmarks/fit_window.py): the default is its lowest score, quoted as measured
    from heli_mj.sysid.member import FIT_WINDOW

    assert study["best"]["fit_window_s"] == FIT_WINDOW == r["settings"]["fit_window_s"]
    rows = {x["fit_window_s"]: x for x in study["rows"]}
    first = rows[1.0]
    e1 = first["errors_mrad"]
    assert (f"With 1-s windows (the default before) the left-out closed loops came out "
            f"{e1['closed loop θ']:.3g} / {e1['closed loop φ']:.3g} mrad, the "
            f"free runs {e1['free run θ']:.3g} / {e1['free run φ']:.3g} mrad") in docs  # fmt: skip
    assert f"the folds took a pitch damping of {span(first['Bp'], 1e3, '.2g')}e-3 N·m·s" in docs
    longer = [x["score"] for x in study["rows"] if x["fit_window_s"] >= 2.0]
    assert f"{min(longer):.2f}–{max(longer):.2f} of the 1-s one" in docs
    assert (f"(3 s: {rows[3.0]['score']:.2f}, 3.5 s: {rows[3.5]['score']:.2f}, 4 s: "
            f"{rows[4.0]['score']:.2f})") in docs  # fmt: skip
    # the study's default row is the benchmark run at the study's commit; the committed run, since (a held axis
    # held in the replays), is within a few per cent of it
    assert rows[FIT_WINDOW]["errors_mrad"]["closed loop θ"] == pytest.approx(1e3 * calm_rms_m[0], rel=0.03)
    # the closed-loop fit's experiment (benchmarks/closed_loop_fit.py)
    c = json.loads((ROOT / "benchmarks" / "closed_loop_fit.json").read_text(encoding="utf-8"))
    ratio = {n: v["value"] / v["preset"] for n, v in c["params"].items()}
    assert f"damping of {c['params']['Bp']['value'] * 1e3:.3g}e-3 N·m·s" in docs
    assert f"comes out {ratio['gain_p']:.2f}× the preset's and the pitch inertia {ratio['Mpp']:.2f}×" in docs
    pd = c["calibrated"]["closed-loop-nominal/pd"]["closed_loop"]
    assert f"predicted to {mrad(pd['rms'][0])} / {mrad(pd['rms'][1])} mrad" in docs
    unseen = [v["closed_loop"]["rms"][0] for k, v in c["calibrated"].items()
              if "closed_loop" in v and k not in c["settings"]["logs"].split(",")]  # fmt: skip
    assert f"to {span(unseen, 1e3, '.2g')} mrad in pitch" in docs
    imp = c["calibrated"]["pitch-impulse"]["window_rms"][0], c["preset"]["pitch-impulse"]["window_rms"][0]
    assert f"(windows {mrad(imp[0])} mrad against {mrad(imp[1])})" in docs


def test_the_stiction_figures_in_the_docs_are_the_committed_study():
    """docs/identification.md's "Stiction" paragraph against benchmarks/stiction_study.json."""
    flat = " ".join((ROOT / "docs" / "identification.md").read_text(encoding="utf-8").split())
    study = json.loads((ROOT / "benchmarks" / "stiction_study.json").read_text(encoding="utf-8"))
    folds = {f["held_out"]: f for f in study["folds"]}
    nominal, added = folds["closed-loop-nominal"], folds["closed-loop-added-mass"]
    s = study["settings"]
    shares = [0.0, *map(float, s["pitch"].split(","))]
    assert (f"(a share of {min(shares):g} to {max(shares):g} stiction, the level at rest kept, a Stribeck speed of "
            f"{s['speed_rad_s']:g} rad/s)") in flat  # fmt: skip
    assert nominal["chosen"] == [0.0, 0.0] and "The added-mass loops choose none." in flat
    assert added["chosen"][1] == 0.0
    chosen, fit = (added["left_out"][k]["pooled_rms"] for k in ("chosen", "fit"))
    assert (f"The nominal loops choose {added['chosen'][0]:g} of the pitch's, and the left-out added-mass loops then "
            f"come out {1e3 * chosen[0]:.3g} / {1e3 * chosen[1]:.3g} mrad against {1e3 * fit[0]:.3g} / "
            f"{1e3 * fit[1]:.3g} without it: the pitch worse, the yaw better.") in flat  # fmt: skip
    assert chosen[0] > fit[0] and chosen[1] < fit[1]
    rows = [g for f in study["folds"] for g in f["grid"]]
    sliding = [g["pooled_rms"][1] for g in rows if g["share"][1] > 0]
    sticking = [g["pooled_rms"][1] for g in rows if g["share"][1] == 0]
    assert min(sliding) > max(sticking)  # every set's yaw worse once the yaw slides under its level at rest
    assert (f"({1e3 * min(sliding):.2g}–{1e3 * max(sliding):.3g} mrad pooled against {1e3 * min(sticking):.3g}–"
            f"{1e3 * max(sticking):.3g})") in flat


def test_the_thrust_term_figures_in_the_docs_are_the_committed_run():
    """docs/identification.md's "A thrust with a linear term" against benchmarks/real_rig_thrust.json (the benchmark
    with lin_p, lin_y freed beside the defaults) and the defaults' run of the same replay (every log as its manifest
    gives it), benchmarks/real_rig_manifests.json."""
    from heli_mj.sysid.member import MEMBER_DEFAULT

    flat = " ".join((ROOT / "docs" / "identification.md").read_text(encoding="utf-8").split())
    lin, r = (json.loads((ROOT / "benchmarks" / f).read_text(encoding="utf-8"))
              for f in ("real_rig_thrust.json", "real_rig_manifests.json"))  # fmt: skip
    assert lin["settings"]["params"] == [*MEMBER_DEFAULT, "lin_p", "lin_y"] and "lin_p" not in MEMBER_DEFAULT
    assert not lin["provisional"] and not lin["provenance"]["code_differs_from_commit"]

    def span(values, fmt: str) -> str:
        return f"{min(values):{fmt}}–{max(values):{fmt}}"

    def mrad(v: float) -> str:
        return f"{v * 1e3:.3g}"

    md = (ROOT / "benchmarks" / "real_rig_thrust.md").read_text(encoding="utf-8")
    run = "`python benchmarks/bench_real_rig.py --data DIR --params +lin_p,lin_y" + (
        "`" if lin["settings"].get("ensemble") == 16 else f" --ensemble {lin['settings'].get('ensemble', 1)}`")
    assert f"({run}," in flat and run + " (" in md  # the docs' command is the one the result reports
    took = [[f["params"][n] for f in lin["folds"]] for n in ("lin_p", "lin_y")]
    assert f"the folds take {span(took[0], '.3g')} V on the main rotor and {span(took[1], '.3g')} V on the tail" in flat
    pairs = ((lin, "lin_p"), (lin, "lin_y"), (lin, "gain_p"), (r, "gain_p"))
    weak = [sum(n in f["not_identifiable"] for f in x["folds"]) for x, n in pairs]
    assert weak[:2] == [len(lin["folds"])] * 2 and weak[3] == 0
    assert (f"weakly determined in all {weak[0]} folds (and with them the main rotor's thrust per V² in {weak[2]}, "
            "which the defaults determine in every fold)") in flat  # fmt: skip
    rest = [g["closed_loop"]["settled_volts_mean"]["heli_mj"] for g in lin["logs"]
            if g["log"].endswith(("/rft", "/srft"))]  # fmt: skip
    rig = [g["closed_loop"]["settled_volts_mean"]["rig"] for g in lin["logs"] if g["log"].endswith(("/rft", "/srft"))]
    assert (f"still rest at Vp {span([v[0] for v in rest], '.2f')} V and Vy {span([v[1] for v in rest], '.2f')} V"
            in flat)  # fmt: skip
    assert all(m[0] - w[0] > 1.0 and w[1] - m[1] > 1.5 for m, w in zip(rest, rig))  # still off the rig's pair
    ours, base = (x["closed_loop"]["plants"]["heli_mj"] for x in (lin, r))
    free, base_free = (x["summary"]["free_run_open_loop"]["heli_mj"] for x in (lin, r))
    assert (f"left-out closed loops come out {mrad(ours['rms'][0])} / {mrad(ours['rms'][1])} mrad against "
            f"{mrad(base['rms'][0])} / {mrad(base['rms'][1])} with the defaults (worst IAE "
            f"{100 * ours['iae_worst'][0]:.0f} % / {100 * ours['iae_worst'][1]:.0f} % against "
            f"{100 * base['iae_worst'][0]:.0f} % / {100 * base['iae_worst'][1]:.0f} %), the free runs "
            f"{mrad(free[0])} / {mrad(free[1])} mrad against {mrad(base_free[0])} / {mrad(base_free[1])}") in flat
    assert all(a > b for a, b in zip([*ours["rms"], *ours["iae_worst"], *free],
                                     [*base["rms"], *base["iae_worst"], *base_free]))  # fmt: skip
    pulse = [next(g for g in x["logs"] if g["log"] == "yaw-pulse")["heli_mj"]["window_rms"][1] for x in (lin, r)]
    assert f"yaw pulse's windows improve ({mrad(pulse[0])} mrad against {mrad(pulse[1])})" in flat
    assert pulse[0] < pulse[1]


def test_the_friction_pull_figures_in_the_docs_are_the_committed_study():
    """docs/identification.md's "One log pulls the pitch friction" paragraph against benchmarks/friction_pull.json:
    the closed loops before the split pull the pitch friction up, their rest does not."""
    flat = " ".join((ROOT / "docs" / "identification.md").read_text(encoding="utf-8").split())
    study = json.loads((ROOT / "benchmarks" / "friction_pull.json").read_text(encoding="utf-8"))
    fits = {f["set"]: f for f in study["fits"]}
    split = study["settings"]["split_s"]
    whole, before, after, alone = (fits[k] for k in ("whole", "before", "after", "impulse alone"))
    assert all(f["fit_status"] == "identified" for f in fits.values())
    locked = benchmark_module("bench_real_rig").locked_words(study["settings"])  # as the study ran
    assert (f"cut at {split:g} s (`python benchmarks/friction_pull.py --data DIR{locked}`, "
            "`benchmarks/friction_pull.md`; "
            "each part a log of its own, as a manifest's `range` makes one), every log but `pitch-impulse` with the "
            f"closed loops before {split:g} s alone takes {1e3 * before['Fp']:#.3g} mN·m (whole: "
            f"{1e3 * whole['Fp']:#.3g}), with them from {split:g} s on alone {1e3 * after['Fp']:#.3g}, and the free "
            f"run comes out {1e3 * before['impulse_free_run']:#.3g} and {1e3 * after['impulse_free_run']:#.3g} mrad "
            f"(whole: {1e3 * whole['impulse_free_run']:#.3g}); `pitch-impulse` alone, with the defaults (which hold "
            f"the tail rotor's parameters it does not drive), takes {1e3 * alone['Fp']:#.3g}.") in flat  # fmt: skip
    steps = study["steps_s"]
    when = f"{steps[0]:g} s" if steps[0] == steps[1] else f"{steps[0]:g}–{steps[1]:g} s"
    assert f"It is the closed loops' first {split:g} s (at rest until the steps at {when}, the steps and their " \
           "settling)" in flat
    # the part before the cut pulls as the whole does; the part after takes near the free swing's friction
    assert abs(before["Fp"] - whole["Fp"]) < abs(after["Fp"] - whole["Fp"])
    assert before["Fp"] > after["Fp"] > alone["Fp"] and after["impulse_free_run"] < whole["impulse_free_run"]


def test_the_locked_yaw_figures_in_the_docs_are_the_committed_study():
    """docs/identification.md's "A yaw locked in the pitch impulse" against benchmarks/locked_study.json: held, the
    impulse alone fits a lag near its logged rotor speeds' and a thrust near the closed loops', and the yaw pulse
    is predicted better with its pitch free."""
    flat = _one_line((ROOT / "docs" / "identification.md").read_text(encoding="utf-8"))
    study = json.loads((ROOT / "benchmarks" / "locked_study.json").read_text(encoding="utf-8"))
    free, held = study["impulse_alone"]["free"], study["impulse_alone"]["held"]
    fold, pulse = study["without_impulse"], study["without_pulse"]

    def mrad(v: float) -> str:
        return f"{v * 1e3:.3g}"

    def value(a, n, scale=1.0):
        return f"{a['params'][n]['value'] * scale:.3g}"

    periods = study["impulse_periods"]
    swings = study["impulse_swings"]
    assert (f"volts would turn a free yaw at up to {held['yaw_rate_peak']:.3g} rad/s. The rig's swing keeps its "
            f"period from the first swing to the third ({periods[0]:.3f}, {periods[1]:.3f} and {periods[2]:.3f} s "
            f"between upward crossings, while the swing falls from {swings[0]:.3g} to {swings[2]:.3g} rad; the "
            f"fourth, at {swings[3]:.3g} rad, where the friction weighs most, {periods[3]:.3f} s)") in flat and len(
        periods) == 4  # fmt: skip
    assert max(periods[:3]) - min(periods[:3]) < 0.01 * periods[0]
    assert (f"Replayed with the yaw free, the impulse alone takes a motor lag of {value(free, 'tau_p')} s and a "
            f"thrust per V² of {value(free, 'gain_p', 1e4)}e-4 N·m/V²; replayed with it held, "
            f"{value(held, 'tau_p')} s") in flat  # fmt: skip
    assert (f"and {value(held, 'gain_p', 1e4)}e-4, near the {1e4 * fold['gain_p']:.3g}e-4 of the fold of every "
            "other log") in flat  # fmt: skip
    g_free, g_held = (a["params"]["gain_p"] for a in (free, held))
    assert (f"(their 95 % intervals do not overlap, but {g_free['value'] / fold['gain_p']:.2g}× apart becomes "
            f"{100 * (1 - g_held['value'] / fold['gain_p']):.0f} %)") in flat  # fmt: skip
    assert not g_held["ci95"][0] <= fold["gain_p"] <= g_held["ci95"][1]
    assert abs(held["params"]["gain_p"]["value"] / fold["gain_p"] - 1) < 0.1 < free["params"]["gain_p"]["value"] / (
        fold["gain_p"]) - 1  # fmt: skip
    assert (f"Its residual falls from {mrad(free['residual'])} to {mrad(held['residual'])} mrad and its own free run "
            f"from {mrad(free['free_run'][0])} to {mrad(held['free_run'][0])} mrad") in flat  # fmt: skip
    assert (f"(free run {mrad(fold['held']['free_run'][0])} against {mrad(fold['free']['free_run'][0])} mrad, "
            f"windows {mrad(fold['held']['windows'][0])} both ways); that fold's pitch friction, "
            f"{1e3 * fold['Fp']:.2g} mN·m") in flat  # fmt: skip
    assert mrad(fold["held"]["windows"][0]) == mrad(fold["free"]["windows"][0])
    assert (f"predicts its free run better with the pitch free ({mrad(pulse['free']['free_run'][1])} against "
            f"{mrad(pulse['held']['free_run'][1])} mrad with the pitch held at 0), its windows a little worse "
            f"({mrad(pulse['free']['windows'][1])} against {mrad(pulse['held']['windows'][1])})") in flat  # fmt: skip
    assert all(a["status"] == "identified" for a in study["impulse_alone"].values())


def test_the_locked_benchmark_figures_in_the_docs_are_the_committed_run():
    """docs/identification.md's "A yaw locked in the pitch impulse" against the main benchmark, which replays the
    impulse with its yaw held (benchmarks/real_rig.json, --locked pitch-impulse:yaw), and the run before it that
    replayed every log as its manifest gives it (benchmarks/real_rig_manifests.json)."""
    flat = _one_line((ROOT / "docs" / "identification.md").read_text(encoding="utf-8"))
    lk = json.loads((ROOT / "benchmarks" / "real_rig.json").read_text(encoding="utf-8"))
    main = json.loads((ROOT / "benchmarks" / "real_rig_manifests.json").read_text(encoding="utf-8"))
    assert lk["settings"]["locked"] == ["pitch-impulse:yaw"] and not main["settings"].get("locked")
    bench = benchmark_module("bench_real_rig")
    assert list(bench.LOCKED) == lk["settings"]["locked"]
    for x, md in ((lk, "real_rig.md"), (main, "real_rig_manifests.md")):  # each md names the command it ran
        assert f"`{bench.command(x['settings'])}` (" in (ROOT / "benchmarks" / md).read_text(encoding="utf-8")
    assert f"(`{bench.command(lk['settings'])}`, `benchmarks/real_rig.md`" in flat

    def mrad(v: float) -> str:
        return f"{v * 1e3:.3g}"

    imp = {r["log"]: r for r in lk["logs"]}["pitch-impulse"]
    imp_main = {r["log"]: r for r in main["logs"]}["pitch-impulse"]
    assert imp["held_axes"] == [False, True]
    assert (f"predicts the impulse's free run far better than with it free: {mrad(imp['author']['free_run_rms'][0])} "
            f"mrad against {mrad(imp_main['author']['free_run_rms'][0])}, where the fold without the impulse comes "
            f"out {mrad(imp['heli_mj']['free_run_rms'][0])} (free: {mrad(imp_main['heli_mj']['free_run_rms'][0])}) "
            f"and the preset {mrad(imp['preset']['free_run_rms'][0])}") in flat  # fmt: skip
    q, q_main = lk["ratios"], main["ratios"]
    assert (f"replayed with the yaw free, as the manifest gives it (`benchmarks/real_rig_manifests.md`), the pitch "
            f"free-run ratio came out {q_main['free_run_open_loop'][0]:.2f}× against {q['free_run_open_loop'][0]:.2f}×"
            ) in flat  # fmt: skip
    cl_main = main["closed_loop"]["plants"]["heli_mj"]
    assert (f"the closed loops {mrad(cl_main['rms'][0])} / {mrad(cl_main['rms'][1])} mrad (worst IAE "
            f"{100 * cl_main['iae_worst'][0]:.0f} % / {100 * cl_main['iae_worst'][1]:.0f} %)") in flat
    rip = [{f["held_out"]: f["ripple"]["ripple"] for f in x["folds"]}["closed-loop-nominal"] for x in (lk, main)]
    assert (f"the nominal fold's closed loops chose another torque ripple there ({rip[1][0] / 1e-5:.2g} / "
            f"{rip[1][1] / 1e-5:.2g} against {rip[0][0] / 1e-5:.2g} / {rip[0][1] / 1e-5:.2g})") in flat
    assert (f"beside the preset, that run was worse on {len(main['worse_than_preset'])} figures against "
            f"{len(lk['worse_than_preset'])}") in flat
