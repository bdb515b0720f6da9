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
command line's options (:class:`~dreamplan.execution.options.RunOptions`): keywords of
``run``, or one ``options=RunOptions(...)``.

Nothing heavy is imported until a function is called, so ``import dreamplan`` stays
light.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

from dreamplan.errors import DreamplanError
from dreamplan.execution.options import DEFAULT_ATTEMPTS, RunHooks, RunOptions

if TYPE_CHECKING:  # pragma: no cover
    from typing_extensions import Unpack

    from dreamplan.execution.episode import StepOutcome
    from dreamplan.reports import PlanReport, RunReport

__all__ = ["imagine", "run", "check_instruction", "RunArguments"]


class RunArguments(TypedDict, total=False):
    """The keyword arguments of :func:`run` besides ``options`` and ``on_step``: where
    and what (``scene``, ``seed``, ``goal``, ``model``, ``out``) and each field of
    :class:`~dreamplan.execution.options.RunOptions` but ``scene_problems``, which
    replaces that field of ``options``."""

    scene: str | Path | None
    seed: int | None
    goal: str | None
    model: str | Path | None
    out: str | Path | None
    controller: str
    controller_options: Mapping[str, Any] | None
    step_timeout_s: float | None
    faults: tuple[str, ...] | list[str] | str
    replan: bool
    max_attempts: int
    choose: int | None
    video: bool
    settle: bool
    force: bool
    robot: str | None


_WHERE = ("scene", "seed", "goal", "model", "out")  #: run's arguments that are not RunOptions fields
_OPTIONS = tuple(f.name for f in fields(RunOptions) if f.name != "scene_problems")  #: those that are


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


def _path(path: str | Path | None) -> Path | None:
    return None if path is None else Path(path)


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
    from dreamplan.execution.pipeline import imagine_plan  # lazy: numpy, the simulation, the planner
    from dreamplan.reports import PlanReport  # lazy: reports reads tasks, which loads numpy

    check_instruction(text, "imagine")
    doc, _ = imagine_plan(
        text,
        seed=seed,
        scene=_path(scene),
        model=_path(model),
        out=_path(out),
        options=RunOptions(video=video, settle=settle, force=force),
    )
    return PlanReport.from_dict(doc)


def run(
    text: str | None = None,
    *,
    options: RunOptions | None = None,
    on_step: Callable[[int, StepOutcome], None] | None = None,
    **arguments: Unpack[RunArguments],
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
    episode.gif; ``robot``: the robot of a seeded scene (``--robot``); ``on_step(k,
    outcome)``: told after each executed step.

    The settings of the run (every keyword but ``scene``, ``seed``, ``goal``, ``model``,
    ``out`` and ``on_step``) are the fields of
    :class:`~dreamplan.execution.options.RunOptions`; ``options`` gives them as one
    object, and a keyword given besides replaces that field. An unknown keyword raises
    ``TypeError`` naming the valid ones.

    Returns the :class:`~dreamplan.reports.RunReport` (report.json, typed); its
    ``exit_code`` is the command's."""
    from dreamplan.execution.pipeline import run_instruction, run_oracle  # lazy: numpy, the simulation, the planner
    from dreamplan.reports import RunReport  # lazy: reports reads tasks, which loads numpy
    from dreamplan.tasks import parse_task  # lazy: numpy

    unknown = sorted(set(arguments) - set(_WHERE) - set(_OPTIONS))
    if unknown:
        raise TypeError(
            f"dreamplan.run() got an unexpected keyword argument {unknown[0]!r}; valid: "
            + ", ".join(("options", "on_step", *_WHERE, *_OPTIONS))
        )
    given: dict[str, Any] = dict(arguments)
    where = {k: given.pop(k, None) for k in _WHERE}
    if isinstance(given.get("faults"), str):
        given["faults"] = (given["faults"],)
    if "faults" in given:
        given["faults"] = tuple(given["faults"])
    if "controller_options" in given:
        given["controller_options"] = dict(given["controller_options"] or {})
    opts = replace(options or RunOptions(), **given)
    goal = where["goal"]
    if (text is None) == (goal is None):
        raise DreamplanError(
            'give an instruction, dreamplan.run("put red on blue"), or goal="red:blue" (the true '
            "plan, no model), not both"
            if text is not None
            else 'say what to do: dreamplan.run("put red on blue"), or goal="red:blue"'
        )
    hooks = RunHooks(on_step=on_step)
    scene, out = _path(where["scene"]), _path(where["out"])
    if goal is not None:
        if opts.choose is not None or opts.faults or not opts.replan or opts.max_attempts != DEFAULT_ATTEMPTS:
            raise DreamplanError(
                "choose, faults, replan and max_attempts apply to instructions; the true plan "
                "(goal=...) has no reading to choose and no planner to recover with"
            )
        report, _ = run_oracle(parse_task(goal), seed=where["seed"], scene=scene, out=out, options=opts, hooks=hooks)
        return RunReport.from_dict(report)
    text = check_instruction(text, "run")
    if not opts.replan and opts.max_attempts != DEFAULT_ATTEMPTS:
        raise DreamplanError(
            "max_attempts has no effect with replan=False (a run without re-planning makes one "
            "attempt); drop one of them"
        )
    report, _ = run_instruction(
        text, seed=where["seed"], scene=scene, model=_path(where["model"]), out=out, options=opts, hooks=hooks
    )
    return RunReport.from_dict(report)
