"""Bad specs and flags: one line naming the field or flag, exit code 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavplan.cli import main
from mavplan.experiments.spec import bundled_specs, load_spec
from mavplan.experiments.tasks import expand
from tests.mavplan.experiments.helpers import write_spec


def _fails(capsys: pytest.CaptureFixture[str], args: list[str], needle: str,
           out: Path) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not out.exists()


@pytest.mark.parametrize("factors, needle", [
    ("wind = [1, 2]", "factors.wind: unknown factor"),
    ("comm_range_m = []", "factors.comm_range_m: empty level list"),
    ("comm_latency_s = [-1.0]", "factors.comm_latency_s[0]: must be >= 0"),
    ("comm_loss = [0.1, 0.1]", "factors.comm_loss: lists a level twice"),
    ("criterion = [\"safest\"]", "factors.criterion[0]: must be one of"),
    ("sensor_false_negative = [1.5]", "factors.sensor_false_negative[0]: must be <= 1"),
    ("sensor_false_positive = [-0.1]", "factors.sensor_false_positive[0]: must be >= 0"),
])
def test_bad_factor_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                             factors: str, needle: str) -> None:
    spec = write_spec(tmp_path, factors=factors)
    out = tmp_path / "out"
    _fails(capsys, ["experiment", str(spec), "--out", str(out)], f"tiny.toml: {needle}", out)


def test_bad_seeds_and_generator_fields(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    spec = write_spec(tmp_path, seeds=0)
    _fails(capsys, ["experiment", str(spec), "--out", str(out)], "tiny.toml: seeds", out)
    spec.write_text(spec.read_text().replace("seeds = 0", "seeds = 2")
                    .replace('layout = "uniform"', 'layout = "spiral"'))
    _fails(capsys, ["experiment", str(spec), "--out", str(out)],
           "tiny.toml: generator[0].layout", out)


@pytest.mark.parametrize("flags, needle", [
    (["--scheduler", "127.0.0.1:8786"], "--scheduler: expected tcp://HOST:PORT"),
    (["--scheduler", "tcp://127.0.0.1:99999"], "--scheduler: expected tcp://HOST:PORT"),
    (["--workers", "0"], "--workers: must be >= 1"),
])
def test_bad_flag_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                           flags: list[str], needle: str) -> None:
    spec = write_spec(tmp_path)
    out = tmp_path / "out"
    _fails(capsys, ["experiment", str(spec), "--out", str(out), *flags], needle, out)


@pytest.mark.slow   # the dask client tries for its whole 10 s connect timeout
def test_unreachable_scheduler_writes_nothing(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    from tests.conftest import free_tcp_port

    spec = write_spec(tmp_path)
    out = tmp_path / "out"
    address = f"tcp://127.0.0.1:{free_tcp_port()}"
    _fails(capsys, ["experiment", str(spec), "--out", str(out), "--scheduler", address],
           f"--scheduler: cannot reach {address}", out)


def test_bad_environment_address_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "nowhere")
    spec = write_spec(tmp_path)
    out = tmp_path / "out"
    _fails(capsys, ["experiment", str(spec), "--out", str(out)], "DASK_SCHEDULER_ADDRESS", out)


def test_existing_results_need_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mavplan.experiments.results import ResultStore

    spec = write_spec(tmp_path)
    out = tmp_path / "out"
    ResultStore(out).append([])  # nothing: no part file
    (out / "results").mkdir(parents=True)
    (out / "results" / "part-0.parquet").write_bytes(b"")
    assert main(["experiment", str(spec), "--out", str(out)]) == 2
    assert "--out:" in capsys.readouterr().err


def test_bundled_specs_expand_as_documented() -> None:
    assert {"paper-table2", "comms"} <= set(bundled_specs())
    table2 = expand(load_spec("paper-table2"))
    assert len(table2) == 4 * 100
    assert sorted({t.seed for t in table2}) == list(range(100))
    assert {dict(t.levels).get("w") for t in table2} == {1.0, 0.5, 0.0, None}
    assert {dict(t.levels).get("bound") for t in table2} == {1.2, None}
    assert len({t.id for t in table2}) == len(table2)
    assert len(expand(load_spec("comms"))) == 4 * 3 * 10


def test_bad_scenario_ref_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text('seeds = 1\n[[scenario]]\nref = "nowhere"\n[factors]\nw = [1.0]\n')
    out = tmp_path / "out"
    _fails(capsys, ["experiment", str(spec), "--out", str(out)], "s.toml: scenario[0].ref", out)
    spec.write_text('seeds = 1\n[[scenario]]\nref = "small"\nnote = 1\n')
    _fails(capsys, ["experiment", str(spec), "--out", str(out)],
           "s.toml: scenario[0].note: unknown field", out)
