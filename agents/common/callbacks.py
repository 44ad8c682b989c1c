"""Hooks into :func:`~agents.common.runner.run`: callbacks that watch or stop a run, and a sink that stores its evaluations.

A :class:`RunCallback` (as stable-baselines3's callbacks or Optuna's trial callbacks) sees each evaluation as it
ends, each ``tell`` with the agent's time, and the result. Returning True from :meth:`RunCallback.on_evaluation`
or :meth:`RunCallback.on_tell` stops the run: the evaluations done are told, the agent recommends, and the
result has ``stopped=True``. A :class:`TrialSink` is storage (the benchmark's SQLite store, a Dask queue): the
runner writes every evaluation to it as it ends, before the callbacks see it, and adds the agent's ``tell``
time afterwards. An exception raised by a callback or a sink is not the agent's or the env's: it propagates to
the caller of :func:`~agents.common.runner.run`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from exo_gym.errors import ArgumentTypeError

if TYPE_CHECKING:
    from .runner import Evaluation, RunResult

__all__ = ["CallbackLike", "RunCallback", "TrialSink", "as_callbacks"]


class RunCallback:
    """Base class of run callbacks; each hook does nothing by default, override the ones you need."""

    def on_evaluation(self, evaluation: Evaluation) -> bool | None:
        """Called with each :class:`~agents.common.runner.Evaluation` as it ends; return True to stop the run
        after it."""
        return None

    def on_tell(self, evaluations: Sequence[Evaluation], seconds: float) -> bool | None:
        """Called after each ``agent.tell`` with the told evaluations (their ``agent_time`` includes their share)
        and the tell's wall time [s], shared equally by them; return True to stop the run."""
        return None

    def on_end(self, result: RunResult) -> None:
        """Called once with the run's result (also of an interrupted or stopped run, and of a failed one unless
        ``on_error="raise"``)."""
        return


@runtime_checkable
class TrialSink(Protocol):
    """Storage of a run's evaluations, written one by one as they end."""

    def write(self, evaluation: Evaluation) -> None:
        """Store one evaluation (its ``agent_time`` is the ask share; the tell's time comes later)."""

    def add_agent_time(self, evaluations: Sequence[Evaluation], seconds: float) -> None:
        """Add a ``tell``'s wall time ``seconds`` [s], shared equally, to the stored ``evaluations``."""


#: What ``agents.run(callback=...)`` takes: a plain callable of each evaluation (its return value is ignored, as
#: before the protocol), a :class:`RunCallback`, or a sequence of them.
CallbackLike = Callable[["Evaluation"], object] | RunCallback | Iterable[Callable[["Evaluation"], object] | RunCallback]


class _PlainCallback(RunCallback):
    def __init__(self, fn: Callable[[Evaluation], object]) -> None:
        self.fn = fn

    def on_evaluation(self, evaluation: Evaluation) -> None:
        self.fn(evaluation)


class _SinkCallback(RunCallback):
    def __init__(self, sink: TrialSink) -> None:
        self.sink = sink

    def on_evaluation(self, evaluation: Evaluation) -> None:
        self.sink.write(evaluation)

    def on_tell(self, evaluations: Sequence[Evaluation], seconds: float) -> None:
        self.sink.add_agent_time(evaluations, seconds)


def as_callbacks(callback: CallbackLike | None, sink: TrialSink | None = None) -> list[RunCallback]:
    """The run's callbacks in call order: the sink's writer first, then ``callback``'s.

    :raises TypeError: ``callback`` is not a callable or :class:`RunCallback` (or a sequence of them), or
        ``sink`` lacks ``write``/``add_agent_time``
    """
    out: list[RunCallback] = []
    if sink is not None:
        if not isinstance(sink, TrialSink):
            raise ArgumentTypeError(f"sink must have write(evaluation) and add_agent_time(evaluations, seconds), "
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
