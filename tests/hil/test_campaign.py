"""Campaigns (``espsim campaign``): the matrix and its filters, ``--dry-run``, derived seeds, the
results table (one row per run, resume, Parquet), a run that raises, the summary and the
plots; in this process (``--workers 1``). The pools and clusters: test_campaign_pools.py."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

from espsim.dbc.errors import ParameterError
from espsim.hil.campaign.results import ResultsWriter, read_rows, write_parquet
from espsim.hil.campaign.spec import load_campaign, make_run
from espsim.hil.cli import main

SMALL = """\
[campaign]
name = "small"
seed = 3
plot = ["amplitude_a", "mu"]

[base]
scenario = "sine-with-dwell"
duration_s = 5.0

[matrix]
amplitude_a = [2.0, 6.5]
mu = [0.5, 0.9]
esp = [false, true]

[[exclude]]
mu = 0.5
amplitude_a = 6.5
esp = false
"""
"""Seven runs of 5 s (eight combinations, one excluded)."""


def write(tmp_path: Path, text: str = SMALL, name: str = "small.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_matrix_expands_without_the_excluded_combinations(tmp_path: Path) -> None:
    runs = load_campaign(write(tmp_path)).runs()
    assert len(runs) == 7
    assert [r.index for r in runs] == list(range(7))
    combos = {(r.params["amplitude_a"], r.params["mu"], r.params["esp"]) for r in runs}
    assert (6.5, 0.5, False) not in combos
    assert (6.5, 0.5, True) in combos
    assert all(r.params["duration_s"] == 5.0 for r in runs)
    assert len({r.run_id for r in runs}) == 7
    assert len({r.seed for r in runs}) == 7  # derived per run
    again = load_campaign(write(tmp_path)).runs()
    assert [(r.run_id, r.seed) for r in again] == [(r.run_id, r.seed) for r in runs]


def test_the_campaign_seed_and_a_given_seed(tmp_path: Path) -> None:
    other = load_campaign(write(tmp_path, SMALL.replace("seed = 3", "seed = 4"))).runs()
    runs = load_campaign(write(tmp_path)).runs()
    assert {r.seed for r in runs}.isdisjoint({r.seed for r in other})
    fixed = load_campaign(write(tmp_path, SMALL.replace("duration_s = 5.0", "seed = 42"))).runs()
    assert {r.seed for r in fixed} == {42}
    assert make_run(0, {"a": 1}).run_id == make_run(5, {"a": 1}).run_id  # not the index


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("amplitude_a = [2.0, 6.5]", "not a parameter"),
        ("mu = [0.5, 0.9]", "outside (0, 2)"),
        ("esp = [false, true]", "is not true or false"),
    ],
)
def test_a_bad_key_or_value_names_the_file_and_key(
    tmp_path: Path, change: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = {
        "amplitude_a = [2.0, 6.5]": "amplitude_x = [1.5, 3.0]",
        "mu = [0.5, 0.9]": "mu = [0.5, 2.5]",
        "esp = [false, true]": 'esp = ["off"]',
    }[change]
    path = write(tmp_path, SMALL.replace(change, bad).replace('plot = ["amplitude_a", "mu"]', ""))
    with pytest.raises(ParameterError, match=r"matrix\."):
        load_campaign(path)
    assert main(["campaign", str(path), "--dry-run"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("espsim: error: ")
    assert str(path) in err and message in err


def test_dry_run_lists_the_runs_and_runs_none(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path)
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--dry-run", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == "7 runs"
    listed = [set(line.split()[3:]) for line in lines[:-1]]
    assert len(listed) == 7
    assert all({"scenario=sine-with-dwell", "duration_s=5.0"} <= words for words in listed)
    assert any({"amplitude_a=6.5", "mu=0.5", "esp=true"} <= words for words in listed)
    assert not any({"amplitude_a=6.5", "mu=0.5", "esp=false"} <= words for words in listed)
    assert not out.exists()
    assert main(["campaign", str(path), "--dry-run", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [r["run_id"] for r in listed] == [r.run_id for r in load_campaign(path).runs()]


def test_a_campaign_records_every_run_and_resumes_with_nothing_to_do(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, out = write(tmp_path), tmp_path / "out"
    args = ["campaign", str(path), "--workers", "1", "--out", str(out), "--json"]
    code = main(args)
    summary = json.loads(capsys.readouterr().out)
    rows = read_rows(out / "results.csv")
    assert [r["index"] for r in rows] == list(range(7))  # sorted by run at the end
    assert all(r["error"] == "" and r["verdict"] in ("pass", "fail") for r in rows)
    assert all(isinstance(r["m.yaw_rate_ratio_1s"], float | None) for r in rows)
    assert summary["runs"] == summary["done"] == summary["ran"] == 7
    assert summary["passed"] + summary["failed"] == 7 and summary["errors"] == 0
    assert summary["runs_per_minute"] > 0
    assert code == 0
    assert {Path(p).name for p in summary["plots"]} == {"heatmap.png", "esp.png", "metrics.png"}
    for p in summary["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == 7 and table.column("run_id").to_pylist() == [r["run_id"] for r in rows]
    assert main(args) == 0  # again: nothing runs, the same rows
    again = json.loads(capsys.readouterr().out)
    assert (again["ran"], again["skipped"], again["done"]) == (0, 7, 7)
    assert read_rows(out / "results.csv") == rows


def test_resume_redoes_only_the_missing_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from espsim.hil.campaign import execute

    path, out = write(tmp_path), tmp_path / "out"
    ran: list[str] = []
    real = execute.execute_run

    def counting(run: object, **kw: object) -> dict[str, object]:
        ran.append(run.run_id)  # type: ignore[attr-defined]
        return real(run, **kw)  # type: ignore[arg-type]

    runs = load_campaign(path).runs()
    with ResultsWriter(out / "results.csv") as writer:  # a campaign cut short after 3 runs
        for run in runs[:3]:
            writer.write(real(run))
    with (out / "results.csv").open("a") as handle:
        handle.write(f"{runs[3].run_id},3,12")  # a row cut short by a crash
    monkeypatch.setattr(execute, "execute_run", counting)
    assert main(["campaign", str(path), "--workers", "1", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert sorted(ran) == sorted(r.run_id for r in runs[3:])
    assert (summary["skipped"], summary["ran"], summary["done"]) == (3, 4, 7)
    ids = [r["run_id"] for r in read_rows(out / "results.csv")]
    assert ids == [r.run_id for r in runs]


def test_a_run_that_raises_is_recorded_and_the_campaign_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from espsim.hil.loop import run as loop_run

    real = loop_run.run_lockstep

    def sometimes(cfg: loop_run.RunConfig) -> object:
        if cfg.vehicle.road.mu == 0.5:
            raise RuntimeError("the plant diverged\nat 1.2 s")
        return real(cfg)

    monkeypatch.setattr(loop_run, "run_lockstep", sometimes)
    path, out = write(tmp_path), tmp_path / "out"
    code = main(["campaign", str(path), "--workers", "1", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    rows = read_rows(out / "results.csv")
    broken = [r for r in rows if r["error"]]
    assert len(rows) == 7 and len(broken) == 3  # mu 0.5: three runs (one excluded)
    assert all(r["error"] == "RuntimeError: the plant diverged at 1.2 s" for r in broken)
    assert all(r["verdict"] is None for r in broken)
    assert all(r["verdict"] in ("pass", "fail") for r in rows if not r["error"])
    assert summary["errors"] == 3 and summary["passed"] + summary["failed"] == 4
    assert code == 1
    assert "3 runs raised an error" in captured.err and "--retry-errors" in captured.err
    monkeypatch.setattr(loop_run, "run_lockstep", real)  # fixed: --retry-errors redoes them
    assert main(["campaign", str(path), "--workers", "1", "--out", str(out), "--retry-errors"]) == 0
    assert not any(r["error"] for r in read_rows(out / "results.csv"))
    assert len(read_rows(out / "results.csv")) == 7


def test_without_the_dask_extra_dask_fails_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    out = tmp_path / "out"
    code = main(["campaign", str(write(tmp_path)), "--dask", "local", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and err.startswith("espsim: error: ")
    assert "pip install 'espsim[dask]'" in err
    assert not out.exists()


def test_workers_with_a_scheduler_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path)
    assert main(["campaign", str(path), "--dask", "tcp://127.0.0.1:1", "--workers", "2"]) == 1
    assert "--workers" in capsys.readouterr().err


def test_the_results_file_keeps_typed_values_and_widens(tmp_path: Path) -> None:
    path = tmp_path / "r" / "results.csv"
    with ResultsWriter(path) as writer:
        writer.write({"run_id": "a", "index": 0, "esp": True, "mu": 0.5, "error": ""})
        writer.write({"run_id": "b", "index": 1, "esp": False, "mu": 1, "error": "", "m.x": 2.5})
    rows = read_rows(path)
    assert rows[0] == {"run_id": "a", "index": 0, "esp": True, "mu": 0.5, "error": "", "m.x": None}
    assert rows[1]["m.x"] == 2.5 and rows[1]["esp"] is False
    with path.open() as handle:
        assert next(csv.reader(handle)) == ["run_id", "index", "esp", "mu", "error", "m.x"]
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    parquet = write_parquet(rows, tmp_path / "r.parquet")
    assert parquet is not None
    table = pq.read_table(parquet)
    assert table.column("esp").to_pylist() == [True, False]
    assert table.column("mu").to_pylist() == [0.5, 1.0]


def test_the_plots_over_two_parameters_esp_on_and_off(tmp_path: Path) -> None:
    from espsim.hil.campaign.plots import plot_campaign

    rows: list[dict[str, object]] = [
        {
            "run_id": f"{a}{m}{e}",
            "amplitude_a": a,
            "mu": m,
            "esp": e,
            "verdict": "pass" if e or a < 3 else "fail",
            "error": "" if m != 0.3 or a != 5 else "RuntimeError: x",
            "m.ratio": a / 10 * (0.2 if e else 1.0),
        }
        for a in (1, 3, 5)
        for m in (0.3, 0.9)
        for e in (False, True)
    ]
    paths = plot_campaign(rows, tmp_path / "plots", "amplitude_a", "mu")
    assert [p.name for p in paths] == ["heatmap.png", "esp.png", "metrics.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in plot_campaign(rows, tmp_path / "p2", None, None)] == [
        "esp.png",
        "metrics.png",
    ]


def test_the_readme_example_is_the_packaged_example_and_loads() -> None:
    root = Path(__file__).resolve().parents[2]
    example = (root / "examples" / "campaign.toml").read_text()
    readme = (root / "README.md").read_text()
    assert f"```toml\n{example}```" in readme
    campaign = load_campaign(root / "examples" / "campaign.toml")
    runs = campaign.runs()
    assert len(runs) == 32  # 3 x 3 x 2 x 2, less 4 excluded
    assert campaign.plot == ("amplitude_a", "mu")
    faulty = [r for r in runs if r.params["fault"] == "yaw-offset"]
    assert faulty and all('"kind":"offset"' in r.fault_spec for r in faulty)
    assert not any(r.params["mu"] == 0.3 and r.params["amplitude_a"] != 2.0 for r in faulty)


def test_a_fault_of_the_matrix_is_injected_into_its_runs(tmp_path: Path) -> None:
    from espsim.hil.campaign.execute import execute_run

    path = write(
        tmp_path,
        """\
[base]
duration_s = 3.0
amplitude_a = 4.0

[matrix]
fault = ["none", "yaw-offset"]

[faults.yaw-offset]
kind = "offset"
message = "IMU_YawRateAccel"
signal = "IMU_YawRate"
offset = 20.0
start_s = 0.0
""",
    )
    clean, faulty = (execute_run(run) for run in load_campaign(path).runs())
    assert clean["error"] == faulty["error"] == ""
    metrics = [k for k in clean if k.startswith("m.") and isinstance(clean[k], float)]
    assert metrics
    assert any(clean[k] != faulty[k] for k in metrics)
