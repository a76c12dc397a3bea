"""The README's Python examples run as written (in a scratch folder: they write files)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_examples_run(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for code in blocks:  # later blocks go on from the names of earlier ones
        exec(compile(code, str(README), "exec"), namespace)
    assert (tmp_path / "taxi.json").exists()
    assert namespace["target"].advised[:10].sum() > 0  # the identification advised
    assert namespace["policy"].advise_visits == 5
