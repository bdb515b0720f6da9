"""``dreamplan run`` and ``dreamplan imagine``."""

import sys
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, List, Optional

import typer

from dreamplan.api import check_instruction
from dreamplan.cli._common import (
    CONTROLLER_OPTION,
    FORCE,
    INSTRUCTION,
    MAX_SEED,
    MODEL,
    OUT,
    SCENE,
    SEED,
    SETTLE,
    STEP_TIMEOUT,
    app,
    check_range,
    check_step_timeout,
    cli_field,
    flag,
    handle_errors,
    parsed_as,
    print_json,
    run_exit_code,
    stderr_is_terminal,
)
from dreamplan.cli.console import console, shown
from dreamplan.cli.robots import ROBOT_OPTION
from dreamplan.errors import DreamplanError
from dreamplan.execution.options import DEFAULT_ATTEMPTS, DEFAULT_CONTROLLER, RunHooks, RunOptions

__all__ = ["RunArgs", "ImagineArgs", "run_cmd", "imagine_cmd"]


@dataclass(frozen=True)
class RunArgs:
    """``dreamplan run``'s command line, parsed: one field per parameter, in ``--help`` order."""

    instruction: Optional[str] = cli_field(INSTRUCTION)
    goal: Optional[str] = cli_field(
        typer.Option(
            None,
            "--goal",
            help="PICK:PLACE, e.g. red:blue, or several in order "
            "(red:blue,green:red): execute the true plan without "
            "a model (oracle).",
        )
    )
    seed: Optional[int] = cli_field(SEED)
    scene: Optional[Path] = cli_field(SCENE)
    model: Optional[Path] = cli_field(MODEL)
    controller: str = cli_field(
        typer.Option(DEFAULT_CONTROLLER, "--controller", help="Registered controller (see: dreamplan controllers).")
    )
    controller_option: Optional[List[str]] = cli_field(CONTROLLER_OPTION)
    step_timeout: float = cli_field(STEP_TIMEOUT)
    out: Optional[Path] = cli_field(OUT)
    force: bool = cli_field(FORCE)
    settle: bool = cli_field(SETTLE)
    yes: bool = cli_field(
        flag(
            "--yes",
            "-y",
            help="Execute an ok plan without asking for confirmation (never a plan whose verdict is not ok).",
        )
    )
    choose: Optional[int] = cli_field(
        typer.Option(
            None,
            "--choose",
            metavar="K",
            help="Execute alternative K (1-based) of the verdict, e.g. of an ambiguous instruction.",
        )
    )
    as_json: bool = cli_field(flag("--json", help="Print the report as JSON on stdout, nothing else."))
    video: bool = cli_field(flag("--video", help="Also write the episode as an animated GIF (episode.gif)."))
    fault: Optional[List[str]] = cli_field(
        typer.Option(
            None, "--fault", help="Inject a fault into the simulation: drop, miss, moved-target or slip (repeatable)."
        )
    )
    no_replan: bool = cli_field(
        flag("--no-replan", help="Do not re-plan after a failed step (the published, open-loop behaviour).")
    )
    max_attempts: Optional[int] = cli_field(
        typer.Option(
            None, "--max-attempts", help=f"Attempts at the plan, re-plans included (default {DEFAULT_ATTEMPTS})."
        )
    )
    robot: Optional[str] = cli_field(ROBOT_OPTION)

    def run_options(self, settings: Mapping[str, Any]) -> RunOptions:
        """The run's options (``settings``: the parsed ``--controller-option`` values);
        the oracle (``--goal``) takes only those it has: no faults, re-planning or choice."""
        shared = RunOptions(
            controller=self.controller,
            controller_options=settings,
            step_timeout_s=self.step_timeout,
            video=self.video,
            settle=self.settle,
            force=self.force,
            robot=self.robot,
        )
        if self.goal is not None:
            return shared
        return replace(
            shared,
            faults=tuple(self.fault or ()),
            replan=not self.no_replan,
            max_attempts=DEFAULT_ATTEMPTS if self.max_attempts is None else self.max_attempts,
            choose=self.choose,
        )


@app.command("run")
@handle_errors
@parsed_as(RunArgs)
def run_cmd(a: RunArgs) -> None:
    """Plan from an INSTRUCTION with the DreamCell and execute it, or the true plan for --goal.

    After every step the planner checks, from the camera and the joint state, that the
    step did what it should; when it did not, it plans again from what it now sees
    (--no-replan: stop). --goal runs the published Oracle condition.

    Before anything moves the instruction gets a verdict (ok, ambiguous, impossible,
    unsupported, unknown, unfamiliar). Only an ok plan runs; on a terminal an
    ambiguous one asks which reading, and --choose K picks one.

    Exit code 0: the block ended on its target; 1: the run failed; 2: bad input;
    3: needs clarification (the verdict was not ok, or you declined the plan;
    nothing moved; report.json says why); 4: the controller raised, returned an invalid result or exceeded
    --step-timeout (report.json is written).
    """
    # lazy: the registry, the pipeline and tasks load numpy (and more), which --help must not
    from dreamplan.control.registry import parse_options
    from dreamplan.execution.pipeline import run_instruction, run_oracle
    from dreamplan.tasks import parse_task

    settings = parse_options(a.controller_option)
    check_range("--seed", a.seed, 0, MAX_SEED)
    check_step_timeout(a.step_timeout)
    check_range("--choose", a.choose, 1, 100)
    check_range("--max-attempts", a.max_attempts, None, 100)  # below 1: the pipeline's own message

    if a.instruction is None and a.goal is None:
        raise DreamplanError(
            'say what to do: an instruction (dreamplan run "put red on blue") or --goal PICK:PLACE '
            "(the true plan, no model)"
        )
    if a.instruction is not None:
        check_instruction(a.instruction, "run")
    if a.instruction is not None and a.goal is not None:
        raise DreamplanError('give an instruction (dreamplan run "put red on blue") or --goal PICK:PLACE, not both')
    if a.goal is not None and a.choose is not None:
        raise DreamplanError("--choose picks an alternative reading of an instruction; --goal has none")
    if a.goal is not None and (a.fault or a.no_replan or a.max_attempts is not None):
        raise DreamplanError(
            "--fault, --no-replan and --max-attempts apply to instruction runs; the oracle "
            "(--goal) has no planner to recover with"
        )
    if a.no_replan and a.max_attempts is not None:
        raise DreamplanError(
            "--max-attempts has no effect with --no-replan (a run without re-planning makes one "
            "attempt); drop one of them"
        )
    progress = on_step = on_attempt = None
    if not a.as_json and stderr_is_terminal():
        from rich.progress import Progress  # lazy: rich's progress bars only for a run on a terminal

        progress = Progress(transient=True)
        task = progress.add_task("executing", total=5)

        def on_step(i, outcome):  # noqa: ANN001
            progress.update(task, advance=1, description=f"step {i + 1} {outcome.subgoal}")

    if not a.as_json:

        def on_attempt(attempt, nxt):  # noqa: ANN001
            _attempt_note(attempt, nxt, progress)
            if progress is not None and nxt is not None:
                progress.update(task, total=progress.tasks[0].completed + len(nxt.subgoals))

    confirm = clarify = None
    # a person at the keyboard is asked, also when stdout is piped or --json: then on stderr
    terminal = sys.stdin.isatty()
    err = a.as_json or not sys.stdout.isatty()
    if a.instruction is not None and not a.yes and terminal and a.choose is None:

        def confirm(doc, out_dir):  # noqa: ANN001
            _plan_table(doc, out_dir, err=err)
            try:
                return typer.confirm("Execute this plan?", default=True, err=err)
            except (typer.Abort, EOFError):  # ^D or ^C at the question: not a yes
                return False

    if a.instruction is not None and terminal and a.choose is None and not a.yes:

        def clarify(doc, out_dir):  # noqa: ANN001
            return _ask(doc, out_dir, err=err)

    options = a.run_options(settings)

    def go():
        if a.goal is not None:
            return run_oracle(
                parse_task(a.goal),
                seed=a.seed,
                scene=a.scene,
                out=a.out,
                options=options,
                hooks=RunHooks(on_step=on_step),
            )
        return run_instruction(
            a.instruction,
            seed=a.seed,
            scene=a.scene,
            model=a.model,
            out=a.out,
            options=options,
            hooks=RunHooks(on_step=on_step, on_attempt=on_attempt, confirm=confirm, clarify=clarify),
        )

    if progress is not None and confirm is None and clarify is None:
        with progress:
            report, out_dir = go()
    else:
        report, out_dir = go()
    if a.as_json:
        print_json(report)
    elif report.get("needs_clarification"):
        if clarify is None:  # not asked on a terminal: say what the verdict was
            _verdict_view(report["verdict"], out_dir)
        _stopped(report, out_dir)
    elif report.get("declined"):
        console().print(
            f"[yellow]DECLINED[/yellow]: nothing was executed (exit code 3; {shown(out_dir / 'report.json')})"
        )
    else:
        if a.instruction is not None and confirm is None and report.get("imagined_plan"):
            _plan_table(
                {
                    "plan": report["imagined_plan"],
                    "instruction": a.instruction,
                    "images": report["imagined_images"],
                    "verdict": report.get("verdict"),
                    "chosen": report.get("chosen_alternative"),
                    **{
                        k: report[k]
                        for k in ("runs_first", "planned_when_they_start", "steps_planned_now")
                        if k in report
                    },
                },
                out_dir,
            )
        _summary(report, out_dir)
    raise typer.Exit(code=run_exit_code(report))


@dataclass(frozen=True)
class ImagineArgs:
    """``dreamplan imagine``'s command line, parsed: one field per parameter, in ``--help`` order."""

    instruction: Optional[str] = cli_field(INSTRUCTION)
    seed: Optional[int] = cli_field(SEED)
    scene: Optional[Path] = cli_field(SCENE)
    model: Optional[Path] = cli_field(MODEL)
    out: Optional[Path] = cli_field(OUT)
    force: bool = cli_field(FORCE)
    settle: bool = cli_field(SETTLE)
    as_json: bool = cli_field(flag("--json", help="Print plan.json on stdout, nothing else."))
    video: bool = cli_field(flag("--video", help="Also write the imagined plan as an animated GIF (imagined.gif)."))
    robot: Optional[str] = cli_field(ROBOT_OPTION)


@app.command("imagine")
@handle_errors
@parsed_as(ImagineArgs)
def imagine_cmd(a: ImagineArgs) -> None:
    """Imagine the plan for INSTRUCTION and save it (subgoals, predicted images, goals); nothing moves.

    plan.json carries the verdict on the instruction and every alternative reading,
    each with its own plan; imagined_contact_sheet.png is the picture to open (and, when
    the verdict offers several readings or is not ok, one contact sheet per reading).
    Exit code 0: the verdict is ok and its
    plan carries out the reading (or, for several placements, its first ones: run plans
    the rest when each starts); 1: the verdict is ok but the imagined plan does not
    make the placements read (run would refuse it); 2: bad input; 3: needs
    clarification (the verdict is not ok).
    """
    # lazy: the pipeline and the reports load numpy (and more), which --help must not
    from dreamplan.execution.pipeline import imagine_plan
    from dreamplan.reports import plan_exit_code

    if a.instruction is None:
        raise DreamplanError('say what to imagine: an instruction, e.g. dreamplan imagine "put red on blue"')
    check_instruction(a.instruction, "imagine")
    check_range("--seed", a.seed, 0, MAX_SEED)

    shown_first: list[bool] = []  # the plan table was shown before the pictures were written

    def show_plan(early: dict, out_dir: Path) -> None:
        if early["verdict"]["kind"] == "ok":
            _plan_table(early, out_dir, files=False)
            shown_first.append(True)

    doc, out_dir = imagine_plan(
        a.instruction,
        seed=a.seed,
        scene=a.scene,
        model=a.model,
        out=a.out,
        options=RunOptions(video=a.video, settle=a.settle, force=a.force, robot=a.robot),
        on_plan=None if a.as_json else show_plan,
    )
    verdict = doc["verdict"]
    best = verdict["alternatives"][0] if verdict["alternatives"] else {}
    code = plan_exit_code(doc)
    not_carried = verdict["kind"] == "ok" and code != 0
    if a.as_json:
        print_json(doc)
    elif verdict["kind"] == "ok":
        if shown_first:
            _plan_files(doc, out_dir)
        else:
            _plan_table(doc, out_dir)
        if not_carried:
            want = ", then ".join(f"{x['pick']} on {x['place']}" for x in best["placements"])
            made = ", then ".join(f"{x['pick']} on {x['place']}" for x in doc.get("placements") or []) or "nothing"
            console().print(
                f"[red]NOT CARRIED OUT[/red]: the imagined plan does not carry out '{want}' "
                f"(it would put {made}); run would refuse it (exit code 1)"
            )
    else:
        _verdict_view(verdict, out_dir)
    if code:
        raise typer.Exit(code=code)


def _caption(step: dict) -> str:
    """A step of a report or plan (its ``verb``, ``to_obj``, ``with_obj``) in English."""
    from dreamplan.tasks import caption  # lazy: tasks loads numpy

    return caption(step["verb"], step["to_obj"], step.get("with_obj"))


def _attempt_note(attempt, nxt, progress) -> None:  # noqa: ANN001
    """Say on stderr, as it happens, that a step failed and what runs next."""
    bad = attempt.failed_step
    if bad is None:
        return
    con = progress.console if progress is not None else console(stderr=True)
    con.print(f"[yellow]attempt {attempt.number}: step '{bad.subgoal}' failed[/yellow]: {shown(bad.message)}")
    if nxt is not None:
        con.print(
            f"[cyan]{'re-planned' if nxt.source == 're-planned' else 'trying again'}[/cyan] "
            f"({shown(nxt.reason)}): " + ", ".join(str(s) for s in nxt.subgoals)
        )


def _plan_table(doc: dict, out_dir: Path, err: bool = False, files: bool = True) -> None:
    """The plan's table, the verdict and the words not understood; then, with
    ``files``, where its pictures are (:func:`_plan_files`)."""
    from rich.table import Table  # lazy: rich's tables only when one is printed

    t = Table(title=f"imagined plan: {shown(repr(doc['instruction']))}")
    for col in ("step", "subgoal", "probability", "end-effector goal (m)", "gripper"):
        t.add_column(col, overflow="fold")
    first = doc.get("runs_first")  # a task's plan that does not run just as imagined
    n = doc.get("steps_planned_now", 0) if first is not None else len(doc["plan"])
    for i, s in enumerate(doc["plan"][:n], 1):
        pos = ", ".join(f"{v:.3f}" for v in s["goal"]["position"])
        t.add_row(
            str(i), _caption(s), f"{s['probability']:.2f}", pos, "open" if s["goal"]["gripper"] > 0.5 else "closed"
        )
    for i, s in enumerate((first or [])[n:], n + 1):  # planned again on its own: goals come as it runs
        t.add_row(str(i), _caption(s), "-", "(from the camera as it runs)", "-")
    con = console(stderr=err)
    con.print(t)
    if first is not None:
        if n == 0:
            con.print("the imagined plan got the first placement wrong: it was planned again on its own (above)")
        later = doc.get("planned_when_they_start") or []
        con.print(
            "then planned when each starts, from what the camera sees then (the imagined plan did not carry "
            "them out in order): " + (", then ".join(f"{x['pick']} on {x['place']}" for x in later) or "nothing")
        )
    v = doc.get("verdict")
    if v:
        con.print(
            f"verdict: [green]{v['kind']}[/green]: {shown(v['reason'])}"
            if v["kind"] == "ok"
            else f"verdict: [yellow]{v['kind']}[/yellow]: {shown(v['reason'])}"
            + (f" -- executing alternative {doc['chosen']}" if doc.get("chosen") else "")
        )
    if doc.get("unknown_words"):
        con.print(f"words not understood (read as unknown): {', '.join(shown(w) for w in doc['unknown_words'])}")
    if files:
        _plan_files(doc, out_dir, err)


def _plan_files(doc: dict, out_dir: Path, err: bool = False) -> None:
    """Where the imagined plan's contact sheet, plan.json and video are."""
    con = console(stderr=err)
    con.print(f"imagined future: {shown(doc['images']['contact_sheet'])} (plan in {shown(out_dir / 'plan.json')})")
    if doc["images"].get("video"):
        con.print(f"imagined plan as a video: {shown(doc['images']['video'])}")


_KIND_COLOUR = {"ok": "green", "ambiguous": "yellow", "unfamiliar": "yellow"}


def _verdict_view(verdict: dict, out_dir: Path, err: bool = False) -> None:
    """The verdict and its numbered alternatives (reading, probability, contact sheet)."""
    from rich.table import Table  # lazy: rich's tables only when one is printed

    con = console(stderr=err)
    colour = _KIND_COLOUR.get(verdict["kind"], "red")
    con.print(f"verdict: [{colour}]{verdict['kind']}[/{colour}]: {shown(verdict['reason'])}")
    alts = verdict.get("alternatives") or []
    if alts:
        t = Table(title="alternatives")
        for col in ("#", "reading", "probability", "imagined plan"):
            t.add_column(col, overflow="fold")
        for k, a in enumerate(alts, 1):
            t.add_row(
                str(k),
                f"put {a['pick']} on {a['place']}",
                f"{a['probability']:.2f}",
                shown(a.get("contact_sheet") or "-"),
            )
        con.print(t)
    con.print(f"plan and verdict: {shown(out_dir / 'plan.json')}")


def _ask(doc: dict, out_dir: Path, err: bool = False) -> int | None:
    """On a terminal: show the verdict and its alternatives and ask which to execute
    (0 or an empty answer: none); ``err``: on stderr (stdout carries the report)."""
    verdict = doc["verdict"]
    _verdict_view(verdict, out_dir, err=err)
    n = len(verdict["alternatives"])
    question = (
        "Which one should be executed? (1-{n}, 0 for none)"
        if verdict["kind"] == "ambiguous"
        else "Execute alternative 1 anyway? (1 to execute, 0 for none)"
    ).format(n=n)
    while True:
        try:
            answer = typer.prompt(question, default="0", show_default=False, err=err).strip()
        except (EOFError, typer.Abort):
            return None
        if answer.isdigit() and 0 <= int(answer) <= n:
            return int(answer) or None
        typer.echo(f"answer a number from 0 to {n}", err=err)


def _stopped(report: dict, out_dir: Path) -> None:
    con = console()
    v = report["verdict"]
    n = len(v["alternatives"])
    hint = (
        (
            f"; run again with --choose K (1-{n}) to execute one of the alternatives"
            if n > 1
            else "; run again with --choose 1 to execute it"
        )
        if n and v["kind"] in ("ambiguous", "unfamiliar")
        else "; rephrase the instruction"
    )
    con.print(
        f"[yellow]NEEDS CLARIFICATION[/yellow] ({v['kind']}): nothing was executed{shown(hint)} "
        f"(exit code 3; {shown(out_dir / 'report.json')})"
    )


def _summary(report: dict, out_dir: Path) -> None:
    from rich.table import Table  # lazy: rich's tables only when one is printed

    con = console()
    if not report.get("steps"):
        con.print(f"[red]FAILED[/red]: {shown(report.get('message', 'nothing was executed'))}")
        return
    placements = report.get("placements") or []
    what = (
        ", then ".join(f"{p['pick']} on {p['place']}" for p in placements)
        or f"{report['goal']['pick']} on {report['goal']['place']}"
    )
    table = Table(title=f"{report['mode']}: {what} ({shown(report['scene'])}, {shown(report['controller'])})")
    attempts = report.get("attempts") or []
    attempt_of = {k: a["attempt"] for a in attempts for k in a["steps"]}
    retried = any(a.get("source") != "plan" for a in attempts)  # a task's placements each start with "plan"
    cols = (
        ("step", "attempt", "subgoal", "error cm", "time s", "ok")
        if retried
        else ("step", "subgoal", "error cm", "time s", "ok")
    )
    for col in cols:
        table.add_column(col, overflow="fold")
    for i, s in enumerate(report["steps"], 1):
        row = [
            str(i),
            _caption(s),
            f"{s['error_cm']:.2f}",
            f"{s['time_s']:.2f}",
            ("yes" if s["ok"] else f"no: {shown(s['message'])}") + (f" ({shown(s['note'])})" if s.get("note") else ""),
        ]
        if retried:
            row.insert(1, str(attempt_of.get(i, "")))
        table.add_row(*row)
    for s in report.get("skipped", []):
        row = [str(s["step"]), _caption(s), "-", "-", "skipped"]
        if retried:
            row.insert(1, "-")
        table.add_row(*row)
    con.print(table)
    for f in report.get("faults") or []:
        con.print(f"fault injected: {f['fault']} at step {f['step']} ({f['verb']})")
    if retried:
        con.print(f"{len(attempts)} attempts: " + "; ".join(f"{a['attempt']}. {a['source']}" for a in attempts))
    for n, p in enumerate(placements, 1):
        done = "done" if p["done_in_order"] else "not done"
        con.print(
            f"placement {n}, {p['pick']} on {p['place']}: {done} in order; at the end {p['xy_cm']:.2f} cm "
            f"in xy, {p['z_cm']:.2f} cm in z"
        )
    for a in attempts:  # goals the camera changed: a grasp raised, a block put over the one below
        for c in a.get("checks") or []:
            if c.get("goal_note"):
                con.print(f"camera check, step {c['step']}: {shown(c['goal_note'])}")
    for note in report.get("notes") or []:
        con.print(f"note: {shown(note)}")
    if report.get("stopped"):
        con.print(f"stopped: {shown(report['stopped'])}")
    if report.get("controller_error"):
        con.print(f"[red]CONTROLLER ERROR[/red]: {shown(report['controller_error'])}")
    if report.get("output_error"):
        con.print(f"[red]OUTPUT ERROR[/red] after the arm moved: {shown(report['output_error'])} (exit code 1)")
    pe = report["placement_error_cm"]
    if report.get("disturbed"):
        con.print(f"[red]MOVED A BLOCK NOT ASKED FOR[/red]: {shown(report['message'])}")
    verdict = "[green]SUCCESS[/green]" if report["success"] else "[red]FAILED[/red]"
    worst = " (the worst placement)" if len(placements) > 1 else ""
    con.print(
        f"{verdict}: placement error {pe['xy']:.2f} cm in xy, {pe['z']:.2f} cm in z{worst} "
        f"(limits 1.5 / 0.5 cm); {report['timings']['total_s']:.2f} s"
    )
    con.print(f"report and pictures: {shown(out_dir)} (contact sheet: {shown(report['images']['contact_sheet'])})")
    if report["images"].get("video"):
        con.print(f"video of the episode: {shown(report['images']['video'])}")
