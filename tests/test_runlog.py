"""The shared iteration loop: a run asked to stop saves the iteration it finished and returns."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

import pytest

from robostriker.skills.runlog import run_iterations, start_metrics, stop_requests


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
