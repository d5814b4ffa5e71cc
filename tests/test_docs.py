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


def _shell_commands(text: str) -> list[list[str]]:
    """The ``kiseki`` commands of a document's bash blocks, continuation lines joined,
    comments dropped, ``$M``-style variables of the block substituted."""
    import shlex

    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        env = {}
        for line in joined.splitlines():
            words = shlex.split(line, comments=True)
            if len(words) == 1 and "=" in words[0]:
                name, value = words[0].split("=", 1)
                env[name] = value
            elif words and words[0] == "kiseki":
                out.append([re.sub(r"\$(\w+)", lambda m, e=env: e[m.group(1)], w)
                            for w in words[1:]])
    return out


def test_landing_docs_run_as_written(tmp_path, monkeypatch):
    """docs/landing.md's Python and its commands, in order, from a copy of the repository's
    root (the data they name is in tests/data): each exits 0."""
    from kiseki.cli import main

    text = (ROOT / "docs" / "landing.md").read_text()
    (tmp_path / "tests").symlink_to(ROOT / "tests")
    monkeypatch.chdir(tmp_path)
    for block in re.findall(r"```python\n(.*?)```", text, flags=re.S):
        exec(compile(block, "docs/landing.md", "exec"), {})
    commands = _shell_commands(text)
    assert len(commands) == 6
    for argv in commands:
        fast = ["--samples", "200"] if argv[0] == "land" or "--land" in argv else []
        assert main(argv + fast) == 0, argv
    assert (tmp_path / "est" / "landing" / "landing.json").is_file()
