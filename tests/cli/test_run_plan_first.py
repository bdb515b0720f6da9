"""``dreamplan imagine`` shows the plan before its pictures are written; plan.json and
the ``--json`` output are written and printed only complete, as before."""

from __future__ import annotations

import json

import pytest

import dreamplan.execution.pipeline as pipeline


def _strip(doc: dict) -> dict:
    """plan.json without what differs from one process to the next (timing, paths)."""
    doc = json.loads(json.dumps(doc).replace(doc["out_dir"], "OUT"))
    doc.pop("latency_ms", None)
    doc.get("verdict", {}).pop("latency_ms", None)
    return doc


def test_the_plan_is_shown_before_any_picture_is_written(cli, tmp_path, monkeypatch):
    events: list[str] = []
    real = pipeline._verdict_images

    def pictures(*args, **kwargs):
        events.append("pictures")
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "_verdict_images", pictures)
    import dreamplan.cli.run as run_cli

    real_table = run_cli._plan_table

    def table(doc, out_dir, err=False, files=True):
        events.append("table" if not files else "table and files")
        assert not list(out_dir.glob("*.png"))  # nothing drawn yet
        return real_table(doc, out_dir, err, files)

    monkeypatch.setattr(run_cli, "_plan_table", table)
    res = cli("imagine", "put red on blue", "--seed", "3", "--out", str(tmp_path / "i"))
    assert res.exit_code == 0, res.stdout
    assert events == ["table", "pictures"]
    # the table, then the verdict, then where the pictures are, once each
    out = res.stdout
    assert out.count("imagined plan:") == 1 and out.count("imagined future:") == 1
    assert out.index("imagined plan:") < out.index("verdict: ok") < out.index("imagined future:")
    assert (tmp_path / "i" / "imagined_contact_sheet.png").is_file()


def test_json_output_is_plan_json_complete_and_the_same_with_the_plan_shown_first(cli, tmp_path):
    res = cli("imagine", "put red on blue", "--seed", "3", "--json", "--out", str(tmp_path / "j"))
    assert res.exit_code == 0
    printed = json.loads(res.stdout)  # the whole stdout is the document: no table before it
    written = json.loads((tmp_path / "j" / "plan.json").read_text())
    assert printed == written and written["images"]["contact_sheet"].endswith("imagined_contact_sheet.png")
    shown = cli("imagine", "put red on blue", "--seed", "3", "--out", str(tmp_path / "t"))
    assert shown.exit_code == 0
    assert _strip(json.loads((tmp_path / "t" / "plan.json").read_text())) == _strip(written)


@pytest.mark.parametrize("text", ["put the leftmost block on the one farthest from you"])
def test_a_verdict_that_is_not_ok_is_shown_once_when_complete(cli, tmp_path, text):
    res = cli("imagine", text, "--seed", "3", "--out", str(tmp_path / "a"))
    assert res.exit_code == 3
    assert "imagined plan:" not in res.stdout and res.stdout.count("verdict: ambiguous") == 1
