"""The README's Python example runs; its quick-start commands are the ones CI uses."""

import re
from pathlib import Path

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


def test_benchmark_smoke(capsys):
    import runpy
    import sys

    argv = sys.argv
    sys.argv = ["bench_filter.py", "--quick"]
    try:
        runpy.run_path(str(ROOT / "benchmarks" / "bench_filter.py"), run_name="__main__")
    finally:
        sys.argv = argv
    out = capsys.readouterr().out
    assert "updates/s" in out and "default study" in out
