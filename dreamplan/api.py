"""The Python API: the commands ``dreamplan run`` and ``dreamplan imagine`` as functions.

::

    import dreamplan

    report = dreamplan.run("put red on blue, then green on red", seed=2)
    report.success, report.exit_code, [s.caption for s in report.steps]

    plan = dreamplan.imagine("put the leftmost block on the one farthest from you", seed=3)
    plan.verdict, [str(r) for r in plan.readings]

Each call does what the command does with the same arguments, writes the same files
(into a fresh ``dreamplan-runs/<name>`` unless ``out``) and returns the report the
command prints with ``--json``, typed (:class:`~dreamplan.reports.RunReport`,
:class:`~dreamplan.reports.PlanReport`; ``as_dict()`` is the JSON).

The verdict gate is inside: ``run`` executes an instruction only when its verdict is
``ok`` and the model's plan carries out the reading, or the reading ``choose`` names
(as ``--choose K``); anything else returns a report that says why, with nothing
moved (``exit_code`` 3). There is no prompt: an ``ok`` plan runs as with ``--yes``.
Bad input raises :class:`~dreamplan.errors.DreamplanError` naming what was wrong,
before anything is created. Towers and several placements, re-planning after a failed
step (``replan``, ``max_attempts``), faults, videos and controller settings are the
command line's options (:class:`~dreamplan.execution.options.RunOptions`).

Nothing heavy is imported until a function is called, so ``import dreamplan`` stays
light.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dreamplan.errors import DreamplanError
from dreamplan.execution.options import DEFAULT_ATTEMPTS, DEFAULT_CONTROLLER, DEFAULT_STEP_TIMEOUT_S

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.execution.episode import StepOutcome
    from dreamplan.reports import PlanReport, RunReport

__all__ = ["imagine", "run", "check_instruction"]


def check_instruction(text: Any, command: str = "run") -> str:
    """``text`` if it is an instruction to judge; an empty or blank one (or not a
    string) raises :class:`~dreamplan.errors.DreamplanError` (exit code 2 on the
    command line), before anything is loaded or created."""
    if not isinstance(text, str):
        raise DreamplanError(
            f'the instruction must be text, e.g. dreamplan.{command}("put red on blue"); got {type(text).__name__}'
        )
    if not text.strip():
        raise DreamplanError(f'the instruction is empty; say what to do, e.g. dreamplan {command} "put red on blue"')
    return text


def _scene(scene: str | Path | None) -> Path | None:
    return None if scene is None else Path(scene)


def _out(out: str | Path | None) -> Path | None:
    return None if out is None else Path(out)


def imagine(
    text: str,
    *,
    scene: str | Path | None = None,
    seed: int | None = None,
    model: str | Path | None = None,
    out: str | Path | None = None,
    force: bool = False,
    settle: bool = False,
    video: bool = False,
) -> PlanReport:
    """``dreamplan imagine TEXT``: judge the instruction and imagine its plan in scene
    ``seed`` (default 0) or the MJCF file ``scene``; write plan.json and the pictures
    (``video``: also imagined.gif) into ``out``; nothing moves.

    ``model``: a model directory (default: the shipped one); ``settle``: let physics
    settle the scene first; ``force``: replace an earlier run's files in ``out``.
    Returns the :class:`~dreamplan.reports.PlanReport` (plan.json, typed)."""
    from dreamplan.execution.options import RunOptions
    from dreamplan.execution.pipeline import imagine_plan
    from dreamplan.reports import PlanReport

    check_instruction(text, "imagine")
    doc, _ = imagine_plan(
        text,
        seed=seed,
        scene=_scene(scene),
        model=None if model is None else Path(model),
        out=_out(out),
        options=RunOptions(video=video, settle=settle, force=force),
    )
    return PlanReport.from_dict(doc)


def run(
    text: str | None = None,
    *,
    scene: str | Path | None = None,
    seed: int | None = None,
    controller: str = DEFAULT_CONTROLLER,
    controller_options: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    choose: int | None = None,
    goal: str | None = None,
    model: str | Path | None = None,
    replan: bool = True,
    max_attempts: int = DEFAULT_ATTEMPTS,
    faults: tuple[str, ...] | list[str] = (),
    step_timeout_s: float | None = DEFAULT_STEP_TIMEOUT_S,
    video: bool = False,
    settle: bool = False,
    force: bool = False,
    on_step: Callable[[int, StepOutcome], None] | None = None,
) -> RunReport:
    """``dreamplan run TEXT``: judge the instruction, imagine the plan, execute it with
    ``controller`` (its ``controller_options`` as ``--controller-option``), check every
    step from the camera and re-plan after a failed one; write report.json, plan.json
    and the pictures into ``out``.

    The scene is ``seed`` (default 0) or the MJCF file ``scene``. ``choose``: execute
    reading K (1-based) of the verdict, as ``--choose K``; without it only an ``ok``
    verdict is executed. ``goal="red:blue"`` (or ``"red:blue,green:red"``) instead of
    ``text``: the true plan, no model (``--goal``). ``replan=False``: stop at a failed
    step (``--no-replan``); ``max_attempts``: attempts in all (``--max-attempts``);
    ``faults``: inject ``drop``, ``miss``, ``moved-target`` or ``slip``;
    ``step_timeout_s``: wall time one controller step may take [s]; ``video``: also
    episode.gif; ``on_step(k, outcome)``: told after each executed step.

    Returns the :class:`~dreamplan.reports.RunReport` (report.json, typed); its
    ``exit_code`` is the command's."""
    from dreamplan.execution.options import RunHooks, RunOptions
    from dreamplan.execution.pipeline import run_instruction, run_oracle
    from dreamplan.reports import RunReport

    if (text is None) == (goal is None):
        raise DreamplanError(
            'give an instruction, dreamplan.run("put red on blue"), or goal="red:blue" (the true '
            "plan, no model), not both"
            if text is not None
            else 'say what to do: dreamplan.run("put red on blue"), or goal="red:blue"'
        )
    if isinstance(faults, str):
        faults = (faults,)
    hooks = RunHooks(on_step=on_step)
    settings = dict(controller_options or {})
    if goal is not None:
        from dreamplan.tasks import parse_task

        if choose is not None or faults or not replan or max_attempts != DEFAULT_ATTEMPTS:
            raise DreamplanError(
                "choose, faults, replan and max_attempts apply to instructions; the true plan "
                "(goal=...) has no reading to choose and no planner to recover with"
            )
        report, _ = run_oracle(
            parse_task(goal),
            seed=seed,
            scene=_scene(scene),
            out=_out(out),
            options=RunOptions(
                controller=controller,
                controller_options=settings,
                step_timeout_s=step_timeout_s,
                video=video,
                settle=settle,
                force=force,
            ),
            hooks=hooks,
        )
        return RunReport.from_dict(report)
    check_instruction(text, "run")
    if not replan and max_attempts != DEFAULT_ATTEMPTS:
        raise DreamplanError(
            "max_attempts has no effect with replan=False (a run without re-planning makes one "
            "attempt); drop one of them"
        )
    options = RunOptions(
        controller=controller,
        controller_options=settings,
        step_timeout_s=step_timeout_s,
        faults=tuple(faults),
        replan=replan,
        max_attempts=max_attempts,
        choose=choose,
        video=video,
        settle=settle,
        force=force,
    )
    report, _ = run_instruction(
        text,
        seed=seed,
        scene=_scene(scene),
        model=None if model is None else Path(model),
        out=_out(out),
        options=options,
        hooks=hooks,
    )
    return RunReport.from_dict(report)
