"""What a running bench shows: the ETA leaves out the start-up and the compile (a fake clock, no waiting), and
the command line's summary line comes once the back-end is up (a bad scheduler is one error line)."""

from __future__ import annotations

import io

import pytest

from agents.benchmark.progress import COMPILE_NOTICE, STARTING, ProgressBar

from .conftest import NO_FIXED_PORT


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_the_eta_starts_after_the_first_trials_and_leaves_out_the_start_up():
    clock = FakeClock()
    bar = ProgressBar(100, 0, False, clock=clock)
    assert bar.eta() is None and bar.text().startswith(STARTING)
    clock.now += 90.0  # workers import torch, load the compiled simulator: nothing stored yet
    bar.update(0, None, 0, 4)
    assert bar.eta() is None and bar.text() == f"{STARTING}, units 0/4"
    clock.now += 5.0
    bar.update(10, 0.05, 0, 4)  # the first trials: the rate is measured from here
    assert bar.eta() is None and bar.text() == "ETA -, best reduction 5.0%, units 0/4"
    clock.now += 20.0
    bar.update(30, 0.07, 1, 4)  # 20 trials in 20 s: 70 left take 70 s (the 95 s before are not counted)
    assert bar.eta() == pytest.approx(70.0)
    assert bar.text() == "ETA 1:10, best reduction 7.0%, units 1/4"
    clock.now += 20.0  # no trial for 20 s: the rate falls to 20 in 40 s
    bar.update(30, 0.07, 1, 4)
    assert bar.eta() == pytest.approx(140.0)
    clock.now += 3600.0
    bar.update(99, 0.07, 3, 4)
    assert bar.text().startswith("ETA 0:") and bar.eta() == pytest.approx(3640.0 / 89)
    bar.close()


def test_a_resumed_phase_measures_its_rate_from_its_own_new_trials():
    clock = FakeClock()
    bar = ProgressBar(50, 40, False, clock=clock)  # 40 trials stored by an earlier invocation
    clock.now += 60.0
    bar.update(40)
    assert bar.eta() is None
    clock.now += 1.0
    bar.update(41)
    clock.now += 4.0
    bar.update(45)
    assert bar.eta() == pytest.approx(5.0)


def test_the_bar_says_it_compiles_and_then_what_it_waits_for():
    clock, out = FakeClock(), io.StringIO()
    bar = ProgressBar(8, 0, True, clock=clock, status=COMPILE_NOTICE, file=out)
    assert COMPILE_NOTICE in out.getvalue()
    bar.set_status(STARTING)
    bar.update(0, None, 0, 2)
    assert out.getvalue().rstrip().endswith(f"{STARTING}, units 0/2]")
    clock.now += 10.0
    bar.update(2, None, 0, 2)
    clock.now += 10.0
    bar.update(4, None, 1, 2)
    bar.close()
    assert "ETA 0:20" in out.getvalue()  # 2 trials in 10 s, 4 to go
    assert "trial/s" not in out.getvalue() and "<" not in out.getvalue()  # not tqdm's rate nor its own ETA


def test_hours_are_shown_as_hours():
    clock = FakeClock()
    bar = ProgressBar(10_000, 0, False, clock=clock)
    bar.update(1)
    clock.now += 10.0
    bar.update(11)  # 1 trial/s, 9989 left
    assert bar.text().startswith("ETA 2:46:29")


@pytest.mark.parametrize("address", ["nope://x", "tcp://a b:1"])
def test_a_bad_scheduler_is_one_error_line_and_nothing_else(address, tmp_path, capsys):
    from agents.cli import main

    out = tmp_path / "store"
    assert main(["bench", "optimisers", "--scheduler", address, "--budget", "2", "--seeds", "1", "--agents", "random",
                 "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and "scheduler must be a Dask scheduler address" in captured.err
    assert not out.exists()


def test_an_unreachable_scheduler_is_one_error_line_and_nothing_else(monkeypatch, tmp_path, capsys):
    pytest.importorskip("distributed")
    from agents.benchmark.executor import DaskExecutor, SchedulerError
    from agents.cli import main

    def refuse(self):
        raise SchedulerError(f"cannot reach the Dask scheduler {self.scheduler} within 10 s: refused")

    monkeypatch.setattr(DaskExecutor, "__enter__", refuse)
    assert main(["bench", "optimisers", "--scheduler", "tcp://127.0.0.1:1", "--budget", "2", "--seeds", "1",
                 "--agents", "random", "--out", str(tmp_path / "store")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == ("exo-gym bench: error: cannot reach the Dask scheduler tcp://127.0.0.1:1 "
                            "within 10 s: refused\n")


def test_on_ready_comes_once_the_invocation_is_recorded_and_before_any_trial(tmp_path):
    import tests.toy_env  # noqa: F401  (registers the toy env)
    from agents.benchmark import OptimiserConfig, run_track
    from agents.benchmark.store import Store

    config = OptimiserConfig(agents=("random",), strategies=("3",), seeds=(0,), budget=3,
                             env_id="tests.toy_env:exo_gym_test/Toy-v0")
    seen = []

    def ready():
        with Store(tmp_path, create=False, read_only=True) as store:
            seen.append(([r["status"] for r in store.invocations()], len(store.trials())))

    assert run_track(config, tmp_path, workers=1, progress=False, on_ready=ready).status == "done"
    assert seen == [(["running"], 0)]


@pytest.mark.parametrize("cached", [False, True])
def test_the_bar_says_compiling_while_the_driver_compiles_then_what_it_waits_for(cached, monkeypatch, tmp_path):
    import tests.toy_env  # noqa: F401  (registers the toy env)
    from agents.benchmark import OptimiserConfig, driver, run_track

    events = []

    class Recording(ProgressBar):
        def __init__(self, *args, status=STARTING, **kwargs):
            events.append(("status", status))
            super().__init__(*args, status=status, **kwargs)

        def set_status(self, text):
            events.append(("status", text))
            super().set_status(text)

        def update(self, n, *args, **kwargs):
            events.append(("trials", n))
            super().update(n, *args, **kwargs)

    monkeypatch.setattr(driver, "ProgressBar", Recording)
    monkeypatch.setattr(driver, "_simulated", lambda env_id: True)  # the toy stands in for the simulator
    monkeypatch.setattr(driver, "compiled", lambda: cached)
    monkeypatch.setattr(driver, "warm_up", lambda: events.append(("warm up", None)))
    config = OptimiserConfig(agents=("random",), strategies=("3",), seeds=(0,), budget=3,
                             env_id="tests.toy_env:exo_gym_test/Toy-v0")
    assert run_track(config, tmp_path, workers=1, progress=False).status == "done"
    waiting = "waiting for the first unit to end"
    first = COMPILE_NOTICE if not cached else waiting
    assert events == [("status", first), ("warm up", None), ("status", waiting), ("trials", 3)]


@pytest.mark.slow
@pytest.mark.parametrize("cached", [False, True])
def test_dask_workers_without_the_compiled_simulator_say_they_compile_it(cached, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from agents.benchmark import progress
    from agents.benchmark.executor import WORKERS_COMPILE_NOTICE, DaskExecutor

    monkeypatch.setattr(progress, "compiled", lambda: cached)  # the workers are threads of this process here
    statuses = []
    with (distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                   scheduler_kwargs=NO_FIXED_PORT) as cluster,
          distributed.Client(cluster) as client, DaskExecutor(client) as executor):
        executor.run([], str, None, "", on_done=None, on_crash=None, on_status=statuses.append)
    assert statuses == ([] if cached else [WORKERS_COMPILE_NOTICE, STARTING])
