"""Numeric options are checked by the CLI before anything is claimed or started: a
finite number in range, else one line naming the option, the range and the value
(issue 29, case 7)."""

from __future__ import annotations

import pytest

RUN = ("run", "--goal", "red:blue", "--controller", "servo")


@pytest.mark.parametrize(
    "args, message",
    [
        (("eval", "--episodes", "1000000000000"), "--episodes must be an integer from 1 to 100000"),
        (("eval", "--episodes", "0"), "--episodes must be an integer from 1"),
        (("eval", "--seed-start", "9999"), "--seed-start must be an integer from 10000"),
        (("eval", "--seed-start", str(2**62)), "--seed-start must be an integer from 10000"),
        (("eval", "--workers", "100000"), "--workers must be an integer from 1 to 256"),
        (("eval", "--step-timeout", "inf"), "--step-timeout must be a positive number of seconds"),
        (("collect", "--episodes", "2", "--noise", "nan"), "--noise must be a finite number from 0 to 10"),
        (("collect", "--episodes", "2", "--noise", "-1"), "--noise must be a finite number from 0 to 10"),
        (("collect", "--episodes", "2", "--noise", "inf"), "--noise must be a finite number"),
        (("collect", "--episodes", "20000"), "--episodes must be an integer from 1 to 10000"),
        (("collect", "--episodes", "2", "--seed", "-5"), "--seed must be an integer from 0 to 9999"),
        (("collect", "--episodes", "2", "--shard-size", "0"), "--shard-size must be an integer from 1"),
        (("collect", "--episodes", "2", "--step-timeout", "nan"), "--step-timeout must be a positive number"),
        ((*RUN, "--seed", "-1"), "--seed must be an integer from 0 to 2147483647"),
        ((*RUN, "--seed", str(10**20)), "--seed must be an integer from 0 to 2147483647"),
        ((*RUN, "--step-timeout", "1e300"), "--step-timeout must be a positive number of seconds, at most 86400"),
        (("run", "put red on blue", "--max-attempts", "1000000"), "--max-attempts must be an integer of at most 100"),
        (("run", "put red on blue", "--choose", "0"), "--choose must be an integer from 1 to 100"),
        (("imagine", "put red on blue", "--seed", "-3"), "--seed must be an integer from 0"),
        (("scene", "save", "--seed", str(2**40), "-o", "x.xml"), "--seed must be an integer from 0 to 2147483647"),
        (("train", "--data", "d", "--stage1-epochs", "-1"), "--stage1-epochs must be an integer from 0 to 10000"),
        (("train", "--data", "d", "--stage3-epochs", "10001"), "--stage3-epochs must be an integer from 0 to 10000"),
        (("train", "--data", "d", "--epoch-samples", "0"), "--epoch-samples must be an integer from 1"),
        (("train", "--data", "d", "--seed", "-5"), "--seed must be an integer from 0"),
    ],
)
def test_an_out_of_range_number_is_refused_before_anything_is_claimed(cli, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    needs_out = args[0] in ("eval", "collect", "run", "imagine", "train")
    res = cli(*args, *(("--out", str(tmp_path / "o")) if needs_out else ()))
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert "Traceback" not in res.output
    assert list(tmp_path.iterdir()) == []  # nothing claimed, nothing written


def test_collect_with_nan_noise_writes_no_manifest(cli, tmp_path):
    out = tmp_path / "c"
    res = cli("collect", "--episodes", "1", "--noise", "nan", "--out", str(out))
    assert res.exit_code == 2 and not out.exists()
