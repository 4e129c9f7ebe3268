"""The README's validate example prints the error line it shows, and the exit statuses that
docs/how-to/outputs.md lists are the CLI's (each one that a test can cause, caused)."""

from __future__ import annotations

import re
from pathlib import Path

from click.testing import CliRunner

from _cli_output import messages
from dfswarm.apps import common
from dfswarm.apps.cli import main
from dfswarm.mission.load import bundled_path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
OUTPUTS = (ROOT / "docs" / "how-to" / "outputs.md").read_text()  # the exit statuses


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_validate_example_prints_the_readme_line(tmp_path, monkeypatch):
    blocks = re.findall(r"\n\$ dfswarm validate mission\.toml\n(error: .+?)\n```", README)
    assert blocks, "the README's validate example is gone"
    text = bundled_path("example").read_text()
    assert "sigma = 1.0\n" in text
    monkeypatch.chdir(tmp_path)
    Path("mission.toml").write_text(text.replace("sigma = 1.0\n", "sigma = -1.0\n", 1))
    res = _invoke("validate", "mission.toml")
    assert res.exit_code == 2
    for expected in blocks:  # every copy of the example, as the command prints it
        assert messages(res.stderr) == [expected]


def _documented_statuses() -> dict[int, str]:
    para = re.search(r"Exit status: (.+?)\n\n", OUTPUTS, flags=re.S)
    assert para, "the exit status paragraph of docs/how-to/outputs.md is gone"
    parts = re.split(r"\*\*(\d+)\*\*", para.group(1))[1:]
    return {
        int(code): " ".join(what.split())
        for code, what in zip(parts[::2], parts[1::2], strict=True)
    }


def test_the_documented_exit_statuses_are_the_cli_s():
    documented = _documented_statuses()
    codes = {v for k, v in vars(common).items() if k.startswith("EXIT_")}
    assert set(documented) == codes | {0}
    assert "bad input" in documented[common.EXIT_BAD_INPUT]
    assert "run that went wrong" in documented[common.EXIT_RUN_FAILED]
    assert "could not be written" in documented[common.EXIT_WRITE_FAILED]
    assert "internal error" in documented[common.EXIT_INTERNAL]
    assert "interrupted" in documented[common.EXIT_INTERRUPTED]


def test_the_exit_statuses_come_from_what_the_docs_say(tmp_path, monkeypatch):
    text = bundled_path("example").read_text()
    ok, bad, wild = (tmp_path / f"{n}.toml" for n in ("ok", "bad", "wild"))
    ok.write_text(text.replace("duration = 40.0", "duration = 0.5"))
    bad.write_text(text.replace("sigma = 1.0\n", "sigma = -1.0\n", 1))
    # the largest gain allowed throws the agents across the domain: a run that went wrong
    wild.write_text(  # agent 0 beside its target (the gradient pulls it), no speed limit
        text.replace("alpha = 1.0 ", "alpha = 1e9 ")
        .replace('"switching" ', '"gradient" ')
        .replace("[[-8.0, 8.0],", "[[-4.5, 4.5],")
        .replace("max_speed = 2.0\n", "")
    )
    assert _invoke("run", ok, "--out", tmp_path / "o1", "-q", "--no-figure").exit_code == 0
    assert _invoke("validate", bad).exit_code == common.EXIT_BAD_INPUT
    res = _invoke("run", wild, "--out", tmp_path / "o2", "-q")
    assert res.exit_code == common.EXIT_RUN_FAILED, res.output
    assert "step length is too large" in res.stderr and not (tmp_path / "o2").exists()
    from dfswarm.mission import load

    def bug(source):
        raise KeyError("a bug")

    monkeypatch.setattr(load, "load_scenario", bug)
    assert _invoke("validate", ok).exit_code == common.EXIT_INTERNAL
