"""A model directory, fully verified or refused.

A model directory (written by ``dreamplan export``) holds ONNX graphs, other files
and ``manifest.json``. Nothing in it is trusted until :func:`load_model_dir` has
checked, in this order:

1. the manifest's **schema**: every field the runtime reads is present and of the
   right kind (one message naming each missing or wrong field and what was expected);
2. every **path** the manifest references (``graphs`` values, ``files`` keys) stays
   inside the directory: relative, no ``..``, no symlink leading out; every graph
   is listed under ``files``;
3. the manifest's **own digest**: ``manifest_sha256`` is the sha256 of the
   manifest's canonical content (:func:`manifest_digest`), so an edited vocabulary,
   verb list, normalisation or path is refused;
4. every listed file's **sha256**;
5. every graph **loads** in onnxruntime, and the manifest's **dimensions agree with
   the graphs' own inputs and outputs** (image channels and size, decoded size,
   token window, joint count, subgoal encoding width, number of verbs);
6. every graph the runtime calls keeps the **runtime's contract**
   (:data:`RUNTIME_CONTRACT`): exactly the input names the planner feeds it, the
   output names it reads, each with its element type and shape (number of axes,
   fixed sizes, and sizes that must agree across graphs, such as the latent's), so a
   graph swapped for another and re-sealed is refused at load, naming the graph;
7. the vocabulary has exactly as many words as the language graph's embedding has
   rows (probed by running it on the last id and one past it).

Whatever ``graphs`` and ``files`` list is checked; which graph names a runtime
needs is its own business (``required_graphs``). :func:`write_manifest` is the one
place that seals a manifest (used by ``dreamplan export`` and
``dreamplan eval --record``). Importing this module never imports torch.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

from dreamplan._deps import require
from dreamplan.data.shards import OBJECTS, sha256_file
from dreamplan.errors import DreamplanError
from dreamplan.io import read_json, write_json
from dreamplan.sim.camera import CAMERA_VECTOR_DIM
from dreamplan.tasks import COLOURS, VERBS

__all__ = [
    "MODEL_FORMAT",
    "READABLE_FORMATS",
    "MANIFEST",
    "DIGEST_FIELD",
    "RUNTIME_CONTRACT",
    "Tensor",
    "ModelError",
    "ModelDir",
    "manifest_digest",
    "write_manifest",
    "read_manifest_verified",
    "load_model_dir",
    "verify_files",
    "check_graphs",
]

MODEL_FORMAT = "dreamplan.model/6"  #: 6: ``plan`` gives the imagined block positions of the states it
#: computes and its last step only probes the end, ``images`` reads out the state after the last step;
#: 5: plans of up to three placements with their end predicted (a short ``plan`` graph and ``plan_long``);
#: 4: plan gives the referents' distributions, images the imagined blocks, and a model that places blocks
#: through the camera reads it; 3: one fused plan graph; 2: seven graphs
READABLE_FORMATS = ("dreamplan.model/4", "dreamplan.model/5", MODEL_FORMAT)  #: formats the runtime loads
MANIFEST = "manifest.json"  #: the manifest's file name inside a model directory
DIGEST_FIELD = "manifest_sha256"  #: manifest field holding the digest of the rest of the manifest
_HINT = "; re-export the model with dreamplan export"


class ModelError(DreamplanError):
    """A model directory that is missing, incomplete, corrupt or inconsistent."""


@dataclass(frozen=True)
class ModelDir:
    """A verified model directory: its resolved root, the manifest, one onnxruntime
    session per entry of the manifest's ``graphs``."""

    root: Path
    manifest: dict[str, Any]
    sessions: dict[str, Any]


# -- digest ----------------------------------------------------------------------------
def manifest_digest(manifest: Mapping[str, Any]) -> str:
    """sha256 (hex) of the manifest's canonical content: every field but
    ``manifest_sha256``, as JSON with sorted keys, no whitespace, UTF-8. Reformatting
    the file keeps the digest; changing any value, key or list order does not."""
    content = {k: v for k, v in manifest.items() if k != DIGEST_FIELD}
    canon = json.dumps(content, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(canon.encode("utf-8")).hexdigest()


def write_manifest(root: Path, manifest: Mapping[str, Any]) -> Path:
    """Seal ``manifest`` with its digest and write ``root/manifest.json`` atomically;
    returns the path. The only writer of model manifests."""

    sealed = {k: v for k, v in manifest.items() if k != DIGEST_FIELD}
    sealed[DIGEST_FIELD] = manifest_digest(sealed)
    return write_json(Path(root) / MANIFEST, sealed)


# -- schema ----------------------------------------------------------------------------
def _is_int(v: Any, lo: int = 1) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def _numbers(v: Any, positive: bool = False) -> bool:
    return (
        isinstance(v, list)
        and len(v) > 0
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
        and (not positive or all(x > 0 for x in v))
    )


def _is_sha256(v: Any) -> bool:
    return isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)


def _schema_problems(m: dict[str, Any], required_graphs: Collection[str]) -> list[str]:
    """One message per missing or wrong field: which field, what was expected."""

    problems: list[str] = []

    def check(path: str, value: Any, ok: bool, expected: str) -> bool:
        if value is _MISSING:
            problems.append(f"field {path!r} is missing (expected {expected})")
            return False
        if not ok:
            problems.append(f"field {path!r} is {_short(value)} (expected {expected})")
            return False
        return True

    g = m.get("graphs", _MISSING)
    if check(
        "graphs",
        g,
        isinstance(g, dict)
        and len(g) > 0
        and all(isinstance(k, str) and isinstance(v, str) and v for k, v in g.items()),
        "an object of graph name -> ONNX file path",
    ):
        lacking = [n for n in required_graphs if n not in g]
        if lacking:
            problems.append(
                f"field 'graphs' lacks {', '.join(lacking)} (the planner needs graphs {', '.join(required_graphs)})"
            )
    f = m.get("files", _MISSING)
    check(
        "files",
        f,
        isinstance(f, dict) and len(f) > 0 and all(isinstance(k, str) and k and _is_sha256(v) for k, v in f.items()),
        "an object of file path -> sha256 (64 lowercase hex digits)",
    )
    v = m.get("vocabulary", _MISSING)
    check(
        "vocabulary",
        v,
        isinstance(v, list)
        and len(v) > 2
        and all(isinstance(w, str) for w in v)
        and v[:2] == ["<pad>", "<unk>"]
        and len(set(v)) == len(v),
        "a list of distinct words starting with '<pad>', '<unk>'",
    )
    check("max_tokens", m.get("max_tokens", _MISSING), _is_int(m.get("max_tokens")), "a positive integer")
    check("horizon", m.get("horizon", _MISSING), _is_int(m.get("horizon")), "a positive integer")
    for name, valid in (("verbs", VERBS), ("objects", OBJECTS)):
        x = m.get(name, _MISSING)
        check(
            name,
            x,
            isinstance(x, list) and all(isinstance(w, str) for w in x) and sorted(x) == sorted(valid),
            f"a list of {', '.join(valid)}, each once",
        )
    img = m.get("image", _MISSING)
    if check("image", img, isinstance(img, dict), "an object with size, channels, mean, std"):
        check("image.size", img.get("size", _MISSING), _is_int(img.get("size")), "a positive integer [px]")
        ch = img.get("channels", _MISSING)
        n_ch = len(ch) if isinstance(ch, list) else None
        check(
            "image.channels",
            ch,
            isinstance(ch, list) and len(ch) > 0 and all(isinstance(c, str) for c in ch),
            "a list of channel names",
        )
        for key in ("mean", "std"):
            x = img.get(key, _MISSING)
            check(
                f"image.{key}",
                x,
                _numbers(x, positive=key == "std") and (n_ch is None or len(x) == n_ch),
                f"a list of {n_ch or 'per-channel'} {'positive ' if key == 'std' else ''}numbers, one per channel",
            )
        if "decoded_size" in img:
            check("image.decoded_size", img["decoded_size"], _is_int(img["decoded_size"]), "a positive integer [px]")
    j = m.get("joints", _MISSING)
    if check("joints", j, isinstance(j, dict), "an object with mean and std"):
        jm = j.get("mean", _MISSING)
        check("joints.mean", jm, _numbers(jm), "a list of numbers, one per joint value")
        js = j.get("std", _MISSING)
        check(
            "joints.std",
            js,
            _numbers(js, positive=True) and (not isinstance(jm, list) or len(js) == len(jm)),
            "a list of positive numbers as long as joints.mean",
        )
    d = m.get(DIGEST_FIELD, _MISSING)
    if d is _MISSING:
        problems.append(
            f"field {DIGEST_FIELD!r} is missing (expected the sha256 of the manifest's content, "
            "written by dreamplan export; a manifest without it is not verified)"
        )
    else:
        check(DIGEST_FIELD, d, _is_sha256(d), "64 lowercase hex digits")
    return problems


class _Missing:
    def __repr__(self) -> str:
        return "missing"


_MISSING: Any = _Missing()


def _short(v: Any) -> str:
    text = json.dumps(v) if not isinstance(v, _Missing) else "missing"
    kind = {
        dict: "an object",
        list: "a list",
        str: "a string",
        bool: "a boolean",
        int: "a number",
        float: "a number",
        type(None): "null",
    }.get(type(v), type(v).__name__)
    return f"{kind} {text[:40]}{'...' if len(text) > 40 else ''}"


# -- paths -----------------------------------------------------------------------------
def _path_problem(root: Path, rel: str, what: str) -> str | None:
    """Why ``rel`` (a path from the manifest) does not name a file inside ``root``, or None."""
    if "\\" in rel or PurePosixPath(rel).is_absolute() or PureWindowsPath(rel).drive:
        return f"{what} path {rel!r} is not a relative path inside the model directory"
    if any(part in ("..", "") for part in rel.split("/")) or rel in (".", ""):
        return f"{what} path {rel!r} leaves the model directory ('..' or empty parts are not allowed)"
    resolved = (root / rel).resolve()
    if not resolved.is_relative_to(root.resolve()):
        return f"{what} path {rel!r} resolves to {resolved}, outside the model directory (symlink)"
    return None


# -- reading ---------------------------------------------------------------------------
def read_manifest_verified(root: str | Path, *, required_graphs: Collection[str] = ()) -> dict[str, Any]:
    """The manifest of model directory ``root`` after checks 1-3 (schema, paths,
    digest); raises :class:`ModelError` naming what is wrong. Files are not read."""
    root = Path(root)
    man_path = root / MANIFEST
    if not root.exists() or not root.is_dir():
        what = "does not exist" if not root.exists() else "is a file, not a model directory"
        raise ModelError(
            f"no model at {root}: it {what} (give --model DIR, a directory made by dreamplan export "
            "holding manifest.json and the .onnx graphs)"
        )
    if not man_path.is_file():
        raise ModelError(
            f"no model at {root}: {MANIFEST} is missing (give --model DIR with a model made by dreamplan export)"
        )

    # read once per command: the file is read again only when it changed (read_json's ``shared``), and every
    # check below runs on a copy of what it holds, each time
    manifest = copy.deepcopy(read_json(man_path, ModelError, hint=_HINT, shared=True))
    if not isinstance(manifest, dict):
        raise ModelError(f"{man_path} is not a JSON object{_HINT}")
    if manifest.get("format") not in READABLE_FORMATS:
        raise ModelError(
            f"{man_path} has format {manifest.get('format')!r}, expected "
            f"{' or '.join(repr(f) for f in READABLE_FORMATS)}{_HINT}"
        )
    problems = _schema_problems(manifest, required_graphs)
    if problems:
        raise ModelError(f"{man_path} is not a valid model manifest: {'; '.join(problems)}{_HINT}")
    paths = [(rel, f"graph {name!r}") for name, rel in manifest["graphs"].items()]
    paths += [(rel, "file") for rel in manifest["files"]]
    problems = [p for rel, what in paths if (p := _path_problem(root, rel, what))]
    problems += [
        f"graph {name!r} file {rel!r} is not listed under 'files' (every file the model uses must carry a checksum)"
        for name, rel in manifest["graphs"].items()
        if rel not in manifest["files"]
    ]
    if problems:
        raise ModelError(f"{man_path} is refused: {'; '.join(dict.fromkeys(problems))}")
    if manifest_digest(manifest) != manifest[DIGEST_FIELD]:
        raise ModelError(
            f"{man_path} was changed after export: its content does not match its "
            f"{DIGEST_FIELD} (an edited vocabulary, verb list, normalisation or path plans "
            "wrongly); restore the model or re-export it"
        )
    return manifest


def load_model_dir(path: str | Path, *, required_graphs: Collection[str] = (), session_options: Any = None) -> ModelDir:
    """Verify model directory ``path`` completely (checks 1-7 of the module docstring)
    and open an onnxruntime session per graph; raises :class:`ModelError` naming the
    first thing that fails."""

    ort = require("onnxruntime")
    root = Path(path)
    manifest = read_manifest_verified(root, required_graphs=required_graphs)
    verify_files(root, manifest)
    if session_options is None:
        session_options = ort.SessionOptions()
        session_options.log_severity_level = 3
    sessions: dict[str, Any] = {}
    for g, fname in manifest["graphs"].items():
        try:
            sessions[g] = ort.InferenceSession(str(root / fname), session_options, providers=["CPUExecutionProvider"])
        except Exception as exc:
            raise ModelError(f"model file {root / fname} cannot be loaded by onnxruntime: {exc}") from exc
    check_graphs(root, manifest, sessions)
    return ModelDir(root, manifest, sessions)


def verify_files(root: Path, manifest: dict[str, Any]) -> None:
    """Check 4: every file the (verified) manifest lists is present with its sha256."""

    for name, digest in manifest["files"].items():
        p = root / name
        if not p.is_file():
            raise ModelError(f"model file {p} is missing")
        if sha256_file(p) != digest:
            raise ModelError(
                f"model file {p} does not match its checksum in {MANIFEST} "
                "(corrupt or replaced); re-export or restore the model"
            )


def check_graphs(root: Path, manifest: dict[str, Any], sessions: Mapping[str, Any]) -> None:
    """Check 5 on the open ``sessions``: the manifest's dimensions and vocabulary agree
    with the graphs; raises :class:`ModelError` naming every disagreement."""

    problems = _dimension_problems(manifest, sessions)
    if not problems:
        problems = _contract_problems(manifest, sessions)
    if not problems:
        problems = _vocabulary_problems(require("onnxruntime"), manifest, sessions)
    if problems:
        raise ModelError(f"model {root} does not match its graphs: {'; '.join(problems)}{_HINT}")


# -- dimensions ------------------------------------------------------------------------
def _expected_dims(m: dict[str, Any]) -> dict[tuple[str, str], list[tuple[int, int, str]]]:
    """(kind, tensor name) -> [(axis, size, manifest field it comes from)]; a negative axis counts
    from the end."""
    img = m["image"]
    ch, s = len(img["channels"]), img["size"]
    image_in = [(1, ch, "image.channels"), (2, s, "image.size"), (3, s, "image.size")]
    out = {
        ("input", "obs0"): image_in,
        ("input", "obst"): image_in,
        ("input", "tokens"): [(1, m["max_tokens"], "max_tokens")],
        ("input", "joints"): [(1, len(m["joints"]["mean"]), "joints.mean")],
        ("input", "g"): [(1, 3 * len(m["verbs"]), "verbs (3 one-hot blocks of that many)")],
        # axes from the end: logits (..., 3 heads, classes), decoded images (..., channels, d, d)
        ("output", "logits"): [(-2, 3, "the three subgoal heads"), (-1, len(m["verbs"]), "verbs")],
    }
    if "decoded_size" in img:
        d = img["decoded_size"]
        out[("output", "image")] = [
            (-3, ch, "image.channels"),
            (-2, d, "image.decoded_size"),
            (-1, d, "image.decoded_size"),
        ]
    return out


def _dimension_problems(m: dict[str, Any], sessions: Mapping[str, Any]) -> list[str]:
    """Each disagreement between a manifest dimension and a graph tensor of the same role."""
    want = _expected_dims(m)
    problems = []
    for g, sess in sessions.items():
        for kind, args in (("input", sess.get_inputs()), ("output", sess.get_outputs())):
            for arg in args:
                for axis, size, field in want.get((kind, arg.name), []):
                    shape = list(arg.shape)
                    got = shape[axis] if -len(shape) <= axis < len(shape) else None
                    if isinstance(got, int) and got != size:
                        shown = axis if axis >= 0 else len(shape) + axis
                        problems.append(
                            f"graph {g!r} {kind} {arg.name!r} has shape {shape}, axis {shown} is {got} "
                            f"but the manifest's {field} gives {size}"
                        )
                    elif got is None:
                        problems.append(
                            f"graph {g!r} {kind} {arg.name!r} has shape {shape}, expected at least "
                            f"{axis + 1 if axis >= 0 else -axis} axes"
                        )
    return problems


_DTYPES = {
    "tensor(float)": "float32",
    "tensor(double)": "float64",
    "tensor(int64)": "int64",
    "tensor(int32)": "int32",
    "tensor(bool)": "bool",
}


def _vocabulary_problems(ort: Any, m: dict[str, Any], sessions: Mapping[str, Any]) -> list[str]:
    """The vocabulary must have as many words as the embedding read by ``tokens`` has
    rows: the last word's id must run, one past it must be out of range."""
    import numpy as np

    n = len(m["vocabulary"])
    quiet = ort.RunOptions()
    quiet.log_severity_level = 4  # the out-of-range probe is expected to fail; keep stderr clean
    problems = []
    for g, sess in sessions.items():
        inputs = sess.get_inputs()
        if "tokens" not in [a.name for a in inputs]:
            continue
        feeds = {}
        for a in inputs:
            if a.type not in _DTYPES:
                break
            shape = [d if isinstance(d, int) and d > 0 else 1 for d in a.shape]
            feeds[a.name] = np.zeros(shape, _DTYPES[a.type])
        else:

            def runs(token_id: int) -> bool:
                feeds["tokens"].flat[0] = token_id
                try:
                    sess.run(None, feeds, quiet)
                    return True
                except Exception:
                    return False

            if not runs(n - 1):
                problems.append(
                    f"graph {g!r} cannot embed token id {n - 1} (the last of the vocabulary's {n} "
                    "words): the vocabulary is longer than the graph's embedding"
                )
            elif runs(n):
                problems.append(
                    f"graph {g!r} accepts token id {n} but the vocabulary has only {n} words: "
                    "the vocabulary is shorter than the graph's embedding"
                )
    return problems


# -- the runtime's contract --------------------------------------------------------------
@dataclass(frozen=True)
class Tensor:
    """One tensor of the runtime's contract: its ONNX element type and its axes, each an
    int (that size), ``"*"`` (any size: the batch, the words, the steps) or a symbol
    whose size comes from the manifest or must agree wherever it appears (see
    :func:`_symbols`). ``optional``: fed only when the graph declares it (inputs), or
    read only when the graph gives it (outputs)."""

    dtype: str
    axes: tuple[int | str, ...]
    optional: bool = False


def _f(*axes: int | str, optional: bool = False) -> Tensor:
    return Tensor("tensor(float)", axes, optional)


def _i64(*axes: int | str) -> Tensor:
    return Tensor("tensor(int64)", axes)


_LATENT = _f("*", "L", "Q", "Q")  #: a latent state: channels L, side Q (the image side / 4)
_CAMERA = _f("*", "CAM", optional=True)  #: the camera calibration vector, for models that place through it
_PLAN = {
    "inputs": {"tokens": _i64("*", "*"), "z": _LATENT, "camera": _CAMERA},
    "outputs": {
        "logits": _f("*", "*", 3, "K"),
        "subgoals": _i64("*", "*", 3),
        "goals": _f("*", "*", 8),
        "states": _f("*", "*", "L", "Q", "Q"),
        "roles": _f("*", 2, "B", optional=True),
        "blocks": _f("*", "*", "B", 3, optional=True),
        "pixels": _f("*", "*", "B", 2, optional=True),
    },
}

#: What :class:`dreamplan.planner.planner.Planner` feeds each graph and reads from it:
#: graph -> {"inputs": {name: Tensor}, "outputs": {name: Tensor}, "first": the output the
#: runtime reads by position}. A graph may declare no input outside its table (the
#: runtime would not feed it) and must give every output that is not optional.
#: Symbols: C image channels, S image size, D decoded size, J joint values, K classes per
#: subgoal head, G = 3 K (the one-hot subgoal), B blocks, CAM camera vector length; L and
#: Q (latent channels and side) must agree across graphs.
RUNTIME_CONTRACT: dict[str, dict[str, Any]] = {
    "encoder": {
        "inputs": {"obs0": _f("*", "C", "S", "S"), "obst": _f("*", "C", "S", "S"), "joints": _f("*", "J")},
        "outputs": {"z": _LATENT},
        "first": "z",
    },
    "plan": _PLAN,
    "plan_long": _PLAN,
    "images": {
        "inputs": {"states": _f("*", "*", "L", "Q", "Q"), "g": _f("*", "G"), "camera": _CAMERA},
        "outputs": {
            "image": _f("*", "*", "C", "D", "D"),
            "last_blocks": _f("*", "B", 3, optional=True),
            "last_pixels": _f("*", "B", 2, optional=True),
            "blocks": _f("*", "*", "B", 3, optional=True),
            "pixels": _f("*", "*", "B", 2, optional=True),
        },
    },
    "actor": {
        "inputs": {"z": _LATENT, "g": _f("*", "G"), "camera": _CAMERA},
        "outputs": {"goal": _f("*", 8)},
        "first": "goal",
    },
    "decoder": {"inputs": {"z": _LATENT}, "outputs": {"image": _f("*", "C", "D", "D")}, "first": "image"},
}


def _symbols(m: dict[str, Any]) -> dict[str, int]:
    """The sizes the manifest fixes; L, Q and (without ``image.decoded_size``) D are
    bound by the first graph that gives them a size."""

    k = len(m["verbs"])
    out = {
        "C": len(m["image"]["channels"]),
        "S": m["image"]["size"],
        "J": len(m["joints"]["mean"]),
        "K": k,
        "G": 3 * k,
        "B": len(COLOURS),
        "CAM": CAMERA_VECTOR_DIM,
    }
    if "decoded_size" in m["image"]:
        out["D"] = m["image"]["decoded_size"]
    return out


def _described(t: Tensor) -> str:
    return f"{t.dtype.removeprefix('tensor(').removesuffix(')')} {list(t.axes)}"


def _contract_problems(m: dict[str, Any], sessions: Mapping[str, Any]) -> list[str]:
    """Each way a graph the runtime calls breaks :data:`RUNTIME_CONTRACT`, naming the
    graph, the tensor and what the runtime needs."""
    sizes = _symbols(m)
    bound_by: dict[str, str] = {}
    problems: list[str] = []
    camera = {
        g for g, sess in sessions.items() if g in RUNTIME_CONTRACT and "camera" in [a.name for a in sess.get_inputs()]
    }
    for g, sess in sessions.items():
        spec = RUNTIME_CONTRACT.get(g)
        if spec is None:
            continue  # a graph this runtime never calls
        for kind, args in (("input", sess.get_inputs()), ("output", sess.get_outputs())):
            want: dict[str, Tensor] = spec[kind + "s"]
            have = {a.name: a for a in args}
            extra = [n for n in have if n not in want] if kind == "input" else []
            lacking = [n for n, t in want.items() if n not in have and not t.optional]
            if extra or lacking:
                problems.append(
                    f"graph {g!r} has {kind}s {', '.join(have) or 'none'}; the runtime "
                    + ("feeds" if kind == "input" else "reads")
                    + " "
                    + ", ".join(f"{n} ({_described(t)}{', optional' if t.optional else ''})" for n, t in want.items())
                    + (f" (unexpected: {', '.join(extra)})" if extra else "")
                    + (f" (missing: {', '.join(lacking)})" if lacking else "")
                )
                continue
            for name, arg in have.items():
                t = want.get(name)
                if t is None:
                    continue  # an output the runtime does not read
                shape = list(arg.shape)
                if arg.type != t.dtype or len(shape) != len(t.axes):
                    problems.append(
                        f"graph {g!r} {kind} {name!r} is {arg.type} of shape {shape}; the runtime needs {_described(t)}"
                    )
                    continue
                for axis, (got, need) in enumerate(zip(shape, t.axes)):
                    if need == "*" or not isinstance(got, int) or got <= 0:
                        continue  # any size, or a size the graph leaves open
                    size = need if isinstance(need, int) else sizes.get(need)
                    if size is None:
                        sizes[need] = got
                        bound_by[need] = f"graph {g!r} {kind} {name!r}"
                    elif got != size:
                        where = f" (as {bound_by[need]})" if need in bound_by else ""
                        problems.append(
                            f"graph {g!r} {kind} {name!r} has shape {shape}: axis {axis} is {got}, "
                            f"the runtime needs {size}{where}"
                        )
        first = spec.get("first")
        outs = [a.name for a in sess.get_outputs()]
        if first and outs and outs[0] != first and first in outs:
            problems.append(
                f"graph {g!r} gives {first!r} as output {outs.index(first) + 1}; the runtime reads it "
                "as the first output"
            )
    users = {g for g in sessions if g in RUNTIME_CONTRACT and "camera" in RUNTIME_CONTRACT[g]["inputs"]}
    if camera and camera != users:
        problems.append(
            f"graphs {', '.join(sorted(camera))} read the camera but {', '.join(sorted(users - camera))} "
            "do not; the runtime feeds the camera to all of them or to none"
        )
    return problems
