"""The README's Python examples run as written (headless, in a scratch directory)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks():
    text = README.read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_python_examples():
    assert len(_python_blocks()) >= 2


@pytest.mark.parametrize("index", range(len(_python_blocks())))
def test_readme_example_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = _python_blocks()[index]
    namespace: dict = {}
    exec(compile(code, f"README.md block {index}", "exec"), namespace)  # noqa: S102
    result = namespace.get("result")
    assert result is not None and result.status == "ok"
    m = result.metrics()
    # the examples track the paper's reference: error far below its 10 mm amplitude
    assert m["pe"] < 1e-3
    assert m["kb_violations"] == 0
