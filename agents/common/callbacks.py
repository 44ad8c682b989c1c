"""Hooks into :func:`~agents.common.runner.run`: callbacks that watch or stop a run, and a sink that stores its trials.

A :class:`RunCallback` (as stable-baselines3's callbacks or Optuna's trial callbacks) sees each trial as it
ends, each ``tell`` with the agent's time, and the result. Returning True from :meth:`RunCallback.on_trial`
or :meth:`RunCallback.on_tell` stops the run: the trials done are told, the agent recommends, and the
result has ``stopped=True``. A :class:`TrialSink` is storage (the benchmark's SQLite store, a Dask queue): the
runner writes every trial to it as it ends, before the callbacks see it, and adds the agent's ``tell``
time afterwards. An exception raised by a callback or a sink is not the agent's or the env's: it propagates to
the caller of :func:`~agents.common.runner.run`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from exo_gym.errors import ArgumentTypeError

if TYPE_CHECKING:
    from .runner import RunResult, Trial

__all__ = ["CallbackLike", "RunCallback", "TrialSink", "as_callbacks"]


class RunCallback:
    """Base class of run callbacks; each hook does nothing by default, override the ones you need."""

    def on_trial(self, trial: Trial) -> bool | None:
        """Called with each :class:`~agents.common.runner.Trial` as it ends; return True to stop the run
        after it."""
        return None

    def on_tell(self, trials: Sequence[Trial], seconds: float) -> bool | None:
        """Called after each ``agent.tell`` with the told trials (their ``agent_time`` includes their share)
        and the tell's wall time [s], shared equally by them; return True to stop the run."""
        return None

    def on_end(self, result: RunResult) -> None:
        """Called once with the run's result (also of an interrupted or stopped run, and of a failed one unless
        ``on_error="raise"``)."""
        return


@runtime_checkable
class TrialSink(Protocol):
    """Storage of a run's trials, written one by one as they end."""

    def write(self, trial: Trial) -> None:
        """Store one trial (its ``agent_time`` is the ask share; the tell's time comes later)."""

    def add_agent_time(self, trials: Sequence[Trial], seconds: float) -> None:
        """Add a ``tell``'s wall time ``seconds`` [s], shared equally, to the stored ``trials``."""


#: What ``agents.run(callback=...)`` takes: a plain callable of each trial (its return value is ignored, as
#: before the protocol), a :class:`RunCallback`, or a sequence of them.
CallbackLike = Callable[["Trial"], object] | RunCallback | Iterable[Callable[["Trial"], object] | RunCallback]


class _PlainCallback(RunCallback):
    def __init__(self, fn: Callable[[Trial], object]) -> None:
        self.fn = fn

    def on_trial(self, trial: Trial) -> None:
        self.fn(trial)


class _SinkCallback(RunCallback):
    def __init__(self, sink: TrialSink) -> None:
        self.sink = sink

    def on_trial(self, trial: Trial) -> None:
        self.sink.write(trial)

    def on_tell(self, trials: Sequence[Trial], seconds: float) -> None:
        self.sink.add_agent_time(trials, seconds)


def as_callbacks(callback: CallbackLike | None, sink: TrialSink | None = None) -> list[RunCallback]:
    """The run's callbacks in call order: the sink's writer first, then ``callback``'s.

    :raises TypeError: ``callback`` is not a callable or :class:`RunCallback` (or a sequence of them), or
        ``sink`` lacks ``write``/``add_agent_time``
    """
    out: list[RunCallback] = []
    if sink is not None:
        if not isinstance(sink, TrialSink):
            raise ArgumentTypeError(f"sink must have write(trial) and add_agent_time(trials, seconds), "
                            f"got {type(sink).__name__}")
        out.append(_SinkCallback(sink))
    if callback is None:
        return out
    items = [callback] if isinstance(callback, RunCallback) or callable(callback) else callback
    if not isinstance(items, Iterable):
        raise ArgumentTypeError(f"callback must be a callable, a RunCallback or a sequence of them, got {type(callback).__name__}")
    for item in items:
        if isinstance(item, RunCallback):
            out.append(item)
        elif callable(item):
            out.append(_PlainCallback(item))
        else:
            raise ArgumentTypeError(f"callback must be a callable, a RunCallback or a sequence of them, got an item of type "
                            f"{type(item).__name__}")
    return out
