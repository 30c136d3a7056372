"""The shared run folder: a run asked to stop saves the iteration it finished and returns; a saved
config is read back, or refused with one error that says why."""

from __future__ import annotations

import json
import os
import signal
import threading
from dataclasses import dataclass
from pathlib import Path

import pytest

from robostriker.mocap.errors import InputError
from robostriker.skills.runlog import read_run_config, run_iterations, start_metrics, stop_requests


@dataclass(frozen=True)
class _Config:
    iterations: int = 10


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, "not a warm-up run folder (no config.json)"),
        ('{"kind": "tracker"', "unreadable run config: "),
        ('{"kind": "tracker", "tracker": {}}', "not a warm-up run (its kind is 'tracker')"),
        ("[1, 2]", "not a warm-up run (its kind is 'list')"),
        ('{"kind": "warmup", "warmup": {"iterations": 7, "bogus": 1}}', "unreadable run config: "),
        ('{"kind": "warmup", "warmup": {"iterations": "ten"}}', "warmup.iterations: expected an integer"),
    ],
)
def test_a_saved_config_that_cannot_be_used_is_one_error(
    tmp_path: Path, text: str | None, message: str
) -> None:
    if text is not None:
        (tmp_path / "config.json").write_text(text)
    with pytest.raises(InputError) as err:
        read_run_config(tmp_path, _Config, kind="warmup", label="warm-up")
    assert message in str(err.value)
    # One message, not one error's text wrapped in another's.
    assert str(err.value).count("run") <= 2, str(err.value)


def test_a_saved_config_is_read_back(tmp_path: Path) -> None:
    (tmp_path / "config.json").write_text(json.dumps({"kind": "warmup", "warmup": {"iterations": 7}}))
    assert read_run_config(tmp_path, _Config, kind="warmup", label="warm-up") == _Config(iterations=7)


@pytest.fixture(autouse=True)
def _main_thread() -> None:
    # Signals reach Python's main thread only; elsewhere the test's own SIGTERM would end the process.
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are handled on the main thread only")


def _loop(run: Path, *, stop_at: int | None, sig: int = signal.SIGTERM) -> tuple[list[int], list[int], Path]:
    done: list[int] = []
    saved: list[int] = []

    def iteration(it: int) -> dict[str, object]:
        done.append(it)
        if it == stop_at:
            os.kill(os.getpid(), sig)
        return {"iteration": it, "loss": 1.0 / it}

    def save(it: int) -> Path:
        saved.append(it)
        return run / f"model_{it}.pt"

    start_metrics(run / "metrics.csv", ("iteration", "loss"))
    last = run_iterations(
        run,
        start=0,
        iterations=40,
        save_every=10,
        iteration=iteration,
        save=save,
        columns=("iteration", "loss"),
        tag="test",
        plot=lambda: None,
    )
    return done, saved, last


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_request_saves_the_finished_iteration_and_returns(tmp_path: Path, sig: int) -> None:
    before = signal.getsignal(sig)
    done, saved, last = _loop(tmp_path, stop_at=13, sig=sig)
    assert done == list(range(1, 14)) and saved == [10, 13] and last == tmp_path / "model_13.pt"
    assert (tmp_path / "metrics.csv").read_text().count("\n") == 14  # header and 13 rows
    assert signal.getsignal(sig) == before  # the handlers are the caller's again


def test_without_a_stop_the_loop_saves_on_its_schedule(tmp_path: Path) -> None:
    done, saved, last = _loop(tmp_path, stop_at=None)
    assert done == list(range(1, 41)) and saved == [10, 20, 30, 40] and last == tmp_path / "model_40.pt"


def test_a_second_request_is_not_caught() -> None:
    with stop_requests() as stop:
        signal.raise_signal(signal.SIGINT)
        assert stop == [signal.SIGINT]
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
