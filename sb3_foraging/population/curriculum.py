"""Game curricula: the games' ``max_steps`` (T_max) or ``comm_range`` as a function of training progress.

The authors' later code trained ScoreG with ``T_max = 30`` (more time to find the partner
and the items, so a fresh population sees successes more often) and the paper evaluates at 10.
A :class:`MaxStepsSchedule` gives T_max for a training progress ``p`` = (steps per agent so far) /
(planned steps per agent), in [0, 1]; :class:`MaxStepsCurriculumCallback` applies it at every turn
boundary to every agent's training game (``game.configure(max_steps=...)``). Evaluation games are
built separately from the run's ``env_kwargs``, whose ``max_steps`` is the schedule's **final**
value, so evaluations always use the final T_max.

Syntax (``max_steps_schedule`` in a YAML entry, ``-params max_steps_schedule:...`` or
``train.py --max-steps-schedule ...``)::

    "10"                    constant 10 (same as no schedule with max_steps 10)
    "30->10@0.5"            30 until half of the budget, then 10
    "30->20@0.3->10@0.6"    30, 20 from p = 0.3, 10 from p = 0.6
    "30->10@0.2:0.8"        30 until p = 0.2, then linearly (rounded to whole steps) to 10 at p = 0.8
    [[0, 30], [0.5, 10]]    a list of (fraction, value) pairs: value from that fraction on
                            (the first fraction must be 0)

Fractions lie in [0, 1] and increase along the string; values are integers >= 1. A change
applies to the episodes in progress too: an episode already past a new, shorter T_max ends at its
next step as a timeout (nothing in the observation shows T_max, only the reward's time bonus).

``comm_range_schedule`` (TemporalG; a YAML / ``-params`` key) takes the same syntax for the
communication range: ``"4->1@0.5"`` lets tokens pass across the whole 5x5 grid for the first half of
the budget, then only between adjacent agents (the paper's range), where the evaluations run.
The shares of a training mixture take it too, with values in [0, 1] (:data:`SHARE_KNOBS`):
``close_scores_schedule: "0->0.6@0.65"`` (ScoreG) draws close score pairs only from 65 % of the
budget on, ``far_talk_schedule: "0.5->0@0.8"`` (TemporalG) mixes far talk in until 80 %;
evaluations play the game without them whatever the schedule says.
:data:`SCHEDULE_KEYS` names the keys and the game knob each sets.

The last change may instead wait for the population's **training success**:
``"0->0.6@success=0.6"`` switches to 0.6 at the first turn boundary where the agents' last
training episodes (SB3's ``ep_success_buffer`` of every agent, pooled) succeed in 60 % or more.
On ScoreG the plateau plays at ~0.5, so a mixture that blocks the escape (close scores) starts
only once the population has begun to leave it, wherever the seed puts that; over 300 pooled
episodes 0.6 is met one or two turns into any rise, a slow one too (docs/plateau.md). The
steps per agent where it fired are kept in ``population.yml`` (``triggers``), so a resumed run
keeps the switch.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Optional, Sequence

from sb3_foraging.population.turn_callbacks import TurnCallback, emit

if TYPE_CHECKING:  # pragma: no cover
    from sb3_foraging.population.driver import TurnDriver

__all__ = ["MaxStepsSchedule", "parse_schedule", "parse_max_steps_schedule", "GameCurriculumCallback",
           "MaxStepsCurriculumCallback", "SCHEDULE_KEY", "SCHEDULE_KEYS", "training_success"]

#: the hyperparameter / config key that holds the T_max schedule
SCHEDULE_KEY = "max_steps_schedule"
#: every schedule key (YAML entry, ``-params``) -> the game keyword it sets at turn boundaries
SCHEDULE_KEYS = {SCHEDULE_KEY: "max_steps", "comm_range_schedule": "comm_range",
                 "close_scores_schedule": "close_scores", "far_talk_schedule": "far_talk"}
#: knobs whose values are shares in [0, 1] (the others are integers >= 1)
SHARE_KNOBS = ("close_scores", "far_talk")

#: training episodes (pooled over the agents) a success trigger needs before it may fire
TRIGGER_MIN_EPISODES = 100

_NUMBER = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_CHANGE = re.compile(rf"^\s*({_NUMBER})\s*@\s*({_NUMBER})\s*(?::\s*({_NUMBER}))?\s*$")
_TRIGGER = re.compile(rf"^\s*({_NUMBER})\s*@\s*success\s*=\s*({_NUMBER})\s*$")


@dataclass(frozen=True)
class MaxStepsSchedule:
    """A game knob (T_max, the communication range, a share) over training progress: ``initial``,
    then ``changes`` ``(start, end, value)``.

    A change with ``start == end`` is a step to ``value`` at ``start``; with ``start < end`` the
    value moves linearly from the previous value to ``value`` between the two fractions. Values
    are integers >= 1 (rounded along a ramp), or with ``share`` floats in [0, 1]. ``trigger``
    ``(threshold, value)`` is a last step that waits for the training success share
    ``threshold`` instead of a fraction; :meth:`value` leaves it out until :meth:`fired_at` places it.
    """

    initial: float
    changes: tuple[tuple[float, float, float], ...] = ()
    share: bool = False
    trigger: Optional[tuple[float, float]] = None

    def __post_init__(self) -> None:
        _check_value(self.initial, str(self), share=self.share)
        last = 0.0
        for start, end, value in self.changes:
            _check_value(value, str(self), share=self.share)
            if not (0.0 <= start <= end <= 1.0) or start < last:
                raise ValueError(
                    f"max_steps_schedule={str(self)!r}: fractions must lie in [0, 1] and increase, "
                    f"got a change at {start}" + (f":{end}" if end != start else "")
                )
            last = end
        if self.trigger is not None:
            threshold, value = self.trigger
            _check_value(value, str(self), share=self.share)
            if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not 0.0 < threshold <= 1.0:
                raise ValueError(f"max_steps_schedule={str(self)!r}: a success trigger needs a share in (0, 1], "
                                 f"got {threshold!r}")

    @property
    def final(self) -> int:
        """The value at the end of training (the one evaluations use)."""
        if self.trigger is not None:
            return self.trigger[1]
        return self.changes[-1][2] if self.changes else self.initial

    @property
    def values(self) -> tuple[int, ...]:
        """Every value the schedule names (the knots)."""
        tail = (self.trigger[1],) if self.trigger is not None else ()
        return (self.initial, *(value for _, _, value in self.changes), *tail)

    def fired_at(self, progress: float) -> "MaxStepsSchedule":
        """The schedule with its success trigger as a step at ``progress`` (not before the last
        change ends); a schedule without a trigger is returned as it is."""
        if self.trigger is None:
            return self
        last = self.changes[-1][1] if self.changes else 0.0
        at = min(max(float(progress), last), 1.0)
        return MaxStepsSchedule(self.initial, (*self.changes, (at, at, self.trigger[1])), self.share)

    def value(self, progress: float) -> float:
        """The value at training progress ``progress`` (clipped to [0, 1])."""
        p = min(max(float(progress), 0.0), 1.0)
        current = float(self.initial)
        for start, end, target in self.changes:
            if p >= end:
                current = float(target)
            elif p > start:  # inside a ramp (start < end)
                current += (target - current) * (p - start) / (end - start)
                break
            else:
                break
        return current if self.share else int(round(current))

    def __str__(self) -> str:
        def fmt(value: float) -> str:
            return f"{value:g}" if self.share else str(value)

        text = fmt(self.initial)
        for start, end, value in self.changes:
            text += f"->{fmt(value)}@{start:g}" + (f":{end:g}" if end != start else "")
        if self.trigger is not None:
            text += f"->{fmt(self.trigger[1])}@success={self.trigger[0]:g}"
        return text


def _check_value(value: Any, spec: str, key: str = SCHEDULE_KEY, share: bool = False) -> float:
    if share:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
            raise ValueError(f"{key}={spec!r}: values must be shares in [0, 1], got {value!r}")
        return float(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{key}={spec!r}: values must be integers >= 1, got {value!r}")
    return value


def _number(text: str, share: bool) -> float:
    """A value of the string syntax: an integer, or for shares any number (checked later)."""
    return int(text) if text.isdigit() and not share else float(text)


def _parse_string(spec: str, key: str, share: bool) -> MaxStepsSchedule:
    parts = spec.split("->")
    head = parts[0].strip()
    if not (re.fullmatch(_NUMBER, head) if share else head.isdigit()):
        raise ValueError(
            f"{key}={spec!r}: must start with " + ("a share, e.g. '0->0.6@0.5' " if share else
                                                   "an integer, e.g. '30->10@0.5' ")
            + "(value->value@fraction[:end_fraction]...)"
        )
    changes, trigger = [], None
    for k, part in enumerate(parts[1:], start=1):
        triggered = _TRIGGER.match(part)
        if triggered is not None:
            if k != len(parts) - 1:
                raise ValueError(f"{key}={spec!r}: a success trigger ({part.strip()!r}) must be the last change")
            trigger = (float(triggered.group(2)), _number(triggered.group(1), share))
            continue
        match = _CHANGE.match(part)
        if match is None:
            raise ValueError(
                f"{key}={spec!r}: cannot read {part!r}; each change is '->value@fraction' (a step), "
                "'->value@start:end' (a linear ramp) or, last, '->value@success=share' (a step once "
                "the training success reaches that share), e.g. '30->10@0.5'"
            )
        value, start, end = _number(match.group(1), share), float(match.group(2)), match.group(3)
        end = start if end is None else float(end)
        if end < start:
            raise ValueError(f"{key}={spec!r}: ramp {part.strip()!r} ends before it starts")
        changes.append((start, end, value))
    return _build(spec, _number(head, share), changes, key, share, trigger)


def _build(spec: Any, initial: float, changes: list, key: str, share: bool,
           trigger: Optional[tuple[float, float]] = None) -> MaxStepsSchedule:
    """The schedule, with validation errors quoting the user's own ``spec``."""
    try:
        return MaxStepsSchedule(initial, tuple(changes), share, trigger)
    except ValueError as exc:
        reason = str(exc).split(": ", 1)[-1]
        raise ValueError(f"{key}={spec!r}: {reason}") from None


def _parse_pairs(spec: Sequence[Any], key: str, share: bool) -> MaxStepsSchedule:
    pairs = []
    for item in spec:
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            raise ValueError(f"{key}={spec!r}: a list must hold (fraction, value) pairs, got {item!r}")
        fraction, value = item
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)):
            raise ValueError(f"{key}={spec!r}: fraction {fraction!r} is not a number")
        pairs.append((float(fraction), value))
    if not pairs or pairs[0][0] != 0.0:
        raise ValueError(f"{key}={spec!r}: the first (fraction, value) pair must start at fraction 0")
    return _build(spec, pairs[0][1], [(f, f, v) for f, v in pairs[1:]], key, share)


def parse_schedule(spec: Any, key: str = SCHEDULE_KEY) -> Optional[MaxStepsSchedule]:
    """A schedule from the syntax of the module docstring (``None`` -> ``None``); errors name ``key``."""
    if key not in SCHEDULE_KEYS:
        raise ValueError(f"unknown schedule key {key!r}; schedule keys: {sorted(SCHEDULE_KEYS)}")
    share = SCHEDULE_KEYS[key] in SHARE_KNOBS
    if spec is None or isinstance(spec, MaxStepsSchedule):
        return spec
    if isinstance(spec, bool):
        raise ValueError(f"{key}={spec!r} must be a string such as '30->10@0.5' or (fraction, value) pairs")
    if isinstance(spec, int) or (share and isinstance(spec, float)):
        return MaxStepsSchedule(_check_value(spec, str(spec), key, share), share=share)
    if isinstance(spec, str):
        return _parse_string(spec, key, share)
    if isinstance(spec, (list, tuple)):
        return _parse_pairs(spec, key, share)
    raise ValueError(f"{key}={spec!r} must be a string such as '30->10@0.5' or (fraction, value) pairs")


def parse_max_steps_schedule(spec: Any) -> Optional[MaxStepsSchedule]:
    """The T_max schedule of ``spec`` (:func:`parse_schedule` for ``max_steps_schedule``)."""
    return parse_schedule(spec, SCHEDULE_KEY)


def training_success(models: Sequence[Any]) -> tuple[float, int]:
    """``(share, episodes)``: the success share of the agents' last training episodes (SB3's
    ``ep_success_buffer`` of each model, pooled); ``(nan, 0)`` before any episode ended."""
    outcomes = [bool(x) for m in models for x in (getattr(m, "ep_success_buffer", None) or ())]
    return (sum(outcomes) / len(outcomes), len(outcomes)) if outcomes else (float("nan"), 0)


class GameCurriculumCallback(TurnCallback):
    """Sets the game keyword ``knob`` of every training game from the schedule at each turn boundary.

    Progress is ``driver.min_steps / driver.total_timesteps_per_agent`` (the same budget the
    learning-rate schedules follow). The value is applied when ``driver.learn`` starts (so a
    resumed run continues where its schedule was) and after every turn, and recorded as
    ``curriculum/<knob>`` on the driver's population logger; ``current`` holds it. A success
    trigger fires at the first turn end where :func:`training_success` reaches its share over at
    least :data:`TRIGGER_MIN_EPISODES` episodes; ``fired_steps`` (steps per agent) is written to
    the driver's manifest (``triggers``) and read back from it on resume.
    """

    def __init__(self, schedule: Any, knob: str = "max_steps", verbose: int = 0) -> None:
        keys = {v: k for k, v in SCHEDULE_KEYS.items()}
        if knob not in keys:
            raise ValueError(f"unknown curriculum knob {knob!r}; knobs: {sorted(keys)}")
        self.knob = knob
        self.schedule = parse_schedule(schedule, keys[knob])
        if self.schedule is None:
            raise ValueError(f"{type(self).__name__} needs a schedule, got None")
        self.verbose = verbose
        self.current: Optional[float] = None
        self.fired_steps: Optional[int] = None

    def _check_trigger(self, driver: "TurnDriver") -> None:
        if self.schedule.trigger is None or self.fired_steps is not None:
            return
        share, episodes = training_success(driver.models)
        if driver.logger is not None and episodes:
            driver.logger.record(f"curriculum/{self.knob}_train_success", share)
        if episodes < TRIGGER_MIN_EPISODES or share < self.schedule.trigger[0]:
            return
        self.fired_steps = int(driver.min_steps)
        manifest = getattr(driver, "manifest", None)
        if manifest is not None:
            manifest.triggers[self.knob] = self.fired_steps
        if self.verbose:
            emit(f"Curriculum: training success {share:.3f} over {episodes} episodes reached "
                 f"{self.schedule.trigger[0]:g}: {self.knob} -> {self.schedule.trigger[1]:g} from "
                 f"{self.fired_steps} steps per agent")

    def _apply(self, driver: "TurnDriver") -> None:
        total = driver.total_timesteps_per_agent or 1
        schedule = self.schedule if self.fired_steps is None else self.schedule.fired_at(self.fired_steps / total)
        value = schedule.value(driver.min_steps / total)
        if value != self.current:
            for vec in driver.vec_envs:
                vec.game.configure(**{self.knob: value})
            if self.verbose and self.current is not None:
                emit(f"Curriculum: {self.knob} {self.current} -> {value} at {driver.min_steps} steps per agent")
            self.current = value
        if driver.logger is not None:
            driver.logger.record(f"curriculum/{self.knob}", value)

    def init_callback(self, driver: "TurnDriver") -> None:
        super().init_callback(driver)
        manifest = getattr(driver, "manifest", None)
        if self.schedule.trigger is not None and manifest is not None and self.knob in manifest.triggers:
            self.fired_steps = int(manifest.triggers[self.knob])
        self._apply(driver)

    def on_turn_end(self, driver: "TurnDriver") -> bool:
        self._check_trigger(driver)
        self._apply(driver)
        return True


class MaxStepsCurriculumCallback(GameCurriculumCallback):
    """The T_max curriculum: :class:`GameCurriculumCallback` of ``max_steps``."""

    def __init__(self, schedule: Any, verbose: int = 0) -> None:
        super().__init__(schedule, "max_steps", verbose)
