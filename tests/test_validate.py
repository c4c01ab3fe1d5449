import subprocess
import sys

from heli_mj import validate


def test_validation_passes_and_reports_model_error():
    report = validate.run(duration=3.0)
    assert report.ok, report.table()
    reported = [r for r in report.rows if r.bound is None]
    assert reported and max(r.yaw for r in reported) > 1e-3  # the cos θ model error is real and shown
    assert "PASS" in report.table()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "heli_mj.cli", *args], capture_output=True, text=True)


def test_cli_bad_input_is_one_line_exit_2(tmp_path):
    out = _cli("validate", "--mjcf", str(tmp_path / "missing.xml"))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "MJCF file not found" in out.stderr
    assert "Traceback" not in out.stderr
    out = _cli("validate", "--duration", "-1")
    assert out.returncode == 2 and "Traceback" not in out.stderr


def test_cli_help():
    out = _cli("validate", "--help")
    assert out.returncode == 0 and "--mjcf" in out.stdout
