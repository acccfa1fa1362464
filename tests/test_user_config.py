"""Issue 17, item 2: a user's own config folder outside the package (``--config-dir``,
``hydra.searchpath=[file://...]``, ``conf/`` of the working directory), seen by the CLI's
pre-checks and by Hydra; the "my lab" example of docs/examples run end to end on a tiny
folder-per-trial F/T log that the test writes."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from framework import cli

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"


def _ft_logs(root: Path) -> Path:
    """ok/ and failed/ trial folders: ft.txt at 200 Hz for 1 s, phases.txt with a 5 ms phase."""
    rng = np.random.default_rng(0)
    for label, n in (("ok", 6), ("failed", 2)):
        for i in range(n):
            d = root / label / f"trial_{i:02d}"
            d.mkdir(parents=True)
            t = np.arange(201) / 200.0
            w = rng.normal(0, 0.2, (201, 6)) + np.sin(3 * t)[:, None]
            if label == "failed":
                w[t >= 0.6, 2] += 20.0  # a jam: 20 N more along z from 0.6 s
            np.savetxt(d / "ft.txt", np.column_stack([t, w]), fmt="%.6f")
            (d / "phases.txt").write_text("approach 0\ncontact 0.51\npress 0.515\n")
    return root


def _lab_conf(root: Path) -> Path:
    conf = root / "experiment"
    conf.mkdir(parents=True)
    shutil.copy(EXAMPLES / "experiment" / "my_lab.yaml", conf / "my_lab.yaml")
    return root


def test_check_overrides_sees_every_kind_of_user_folder(tmp_path, monkeypatch, capsys):
    lab = _lab_conf(tmp_path / "lab_conf")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit):
        cli.check_overrides(["experiment=my_lab"])
    assert "unknown experiment 'my_lab'" in capsys.readouterr().err
    for argv in (["--config-dir", str(lab), "experiment=my_lab"], [f"--config-dir={lab}", "experiment=my_lab"],
                 [f"hydra.searchpath=[file://{lab}]", "experiment=my_lab"],
                 ["hydra.searchpath=[pkg://nothing]", f"hydra.searchpath=[pkg://plugins,file://{lab}]", "experiment=my_lab"]):
        cli.check_overrides(argv)  # no SystemExit
        cli.precompose(argv)
    with pytest.raises(SystemExit):
        cli.check_overrides([f"hydra.searchpath=[file://{tmp_path / 'nowhere'}]", "experiment=my_lab"])
    assert "error: hydra.searchpath entry 'file://" in capsys.readouterr().err
    # conf/ of the working directory: picked up automatically, and handed to Hydra
    shutil.move(str(lab), str(tmp_path / "conf"))
    cli.check_overrides(["experiment=my_lab"])
    argv = cli.with_working_conf(["experiment=my_lab"])
    assert argv == ["experiment=my_lab", f"hydra.searchpath=[file://{(tmp_path / 'conf').resolve()}]"]
    cli.precompose(argv)
    assert cli.with_working_conf(["--config-dir", "conf", "experiment=my_lab"]) == ["--config-dir", "conf",
                                                                                     "experiment=my_lab"]
    # a bad key of the user's experiment is still one line from the pre-composition
    with pytest.raises(SystemExit):
        cli.precompose(argv + ["detector.nope=1"])
    assert capsys.readouterr().err.startswith("error: ")


def test_my_lab_example_runs_end_to_end_from_the_users_conf_folder(tmp_path):
    data = _ft_logs(tmp_path / "ft_logs")
    work = tmp_path / "work"
    _lab_conf(work / "conf")
    r = run_cli(["experiment=my_lab", f"dataset.path={data}", "tracking=none"], work)
    print(r.stdout[-1500:], r.stderr[-1500:])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "merged short phases" in r.stderr and "'contact'" in r.stderr
    assert "missed failures" in r.stdout
    r = run_cli(["--config-dir", str(EXAMPLES), "experiment=my_lab", f"dataset.path={data}", "tracking=none",
                 "detector.short_phases=error"], tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-3000:]
    assert "error: tpem: phase 'contact' of training trial" in r.stderr
