"""The README's Python example runs; its quick-start commands are the ones CI uses."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_readme_python_examples_run():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


def test_ci_runs_the_readme_test_command():
    text = (ROOT / "README.md").read_text()
    command = 'python -m pip install -e ".[test]" && python -m pytest'
    assert command in text
    assert command in (ROOT / ".ci" / "run").read_text()


@pytest.mark.parametrize("script, needles", [
    ("bench_filter.py", ("updates/s", "default study")),
    ("bench_estimators.py", ("smoother", "per measurement", "batch least squares")),
    ("bench_video_rate.py", ("updates/s", "one pass", "arc mean NEES")),
    ("bench_one_path.py", ("arc kernel", "tracker stepped", "end to end")),
])
def test_benchmark_smoke(capsys, script, needles):
    import runpy
    import sys

    argv, path = sys.argv, list(sys.path)
    sys.argv = [script, "--quick"]
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        runpy.run_path(str(ROOT / "benchmarks" / script), run_name="__main__")
    finally:
        sys.argv, sys.path[:] = argv, path
    out = capsys.readouterr().out
    for needle in needles:
        assert needle in out
