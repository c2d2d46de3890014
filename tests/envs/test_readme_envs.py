"""The README's "Gymnasium and PettingZoo" snippet runs as written."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_readme_gymnasium_snippet_runs(monkeypatch, capsys):
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Gymnasium and PettingZoo", 1)[1].split("\n## ", 1)[0]
    code = re.findall(r"```python\n(.*?)```", section, flags=re.S)[0]
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert capsys.readouterr().out.split()[-1] == "True"  # the return is the fitness
    assert namespace["vec"].num_envs == 1024 and namespace["team"].possible_agents[-1] == "mav_3"
