"""Scenes a person edits: a seeded scene saved with ``dreamplan scene save``, one visual
property changed in the MJCF file, then ``dreamplan run "put the X block on the Y
block" --scene FILE --yes`` (exit 0 = done).

    python benchmarks/edited_scenes.py --seeds 10000-10007

Edits (issue 15's list): none, table white (0.92 grey), table dark brown
(0.30 0.22 0.15), sun diffuse 0.6 -> 0.35, sun direction tilted, camera moved 2 cm
sideways and 1 cm up. The colours X, Y are drawn from the seed. Prints, per edit,
how many runs were done (exit 0) and how many stopped for clarification (exit 3,
e.g. the scene called unfamiliar).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

COLOURS = ("red", "green", "yellow", "blue")
EDITS = {
    "none": lambda x: x,
    "table white": lambda x: re.sub(r'(name="table"[^>]*?rgba=")[^"]*"', r'\g<1>0.92 0.92 0.92 1"', x, flags=re.S),
    "table dark brown": lambda x: re.sub(r'(name="table"[^>]*?rgba=")[^"]*"', r'\g<1>0.30 0.22 0.15 1"', x, flags=re.S),
    "light 0.35": lambda x: x.replace('diffuse="0.6 0.6 0.6" castshadow', 'diffuse="0.35 0.35 0.35" castshadow'),
    "light tilted": lambda x: x.replace('dir="-0.2 0 -1"', 'dir="-0.6 0.3 -1"'),
    "camera 2 cm sideways 1 cm up": lambda x: x.replace(
        '<camera name="workspace" pos="0.8 0 0.56"', '<camera name="workspace" pos="0.8 0.02 0.57"'
    ),
}


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="10000-10007", help="first-last scene seed")
    ap.add_argument("--edits", default=",".join(EDITS))
    ap.add_argument("--model", default=None)
    args = ap.parse_args()
    seeds = _seeds(args.seeds)
    with tempfile.TemporaryDirectory(prefix="dreamplan-edited-") as tmp:
        scene = Path(tmp) / "scene.xml"
        for name in args.edits.split(","):
            done = asked = 0
            for seed in seeds:
                subprocess.run(
                    ["dreamplan", "scene", "save", "--seed", str(seed), "--output", str(scene), "--force"],
                    check=True,
                    capture_output=True,
                )
                text = scene.read_text()
                edited = EDITS[name](text)
                if name != "none" and edited == text:
                    raise SystemExit(f"edit {name!r} did not apply to the saved scene")
                scene.write_text(edited)
                a, b = np.random.default_rng(seed).choice(4, 2, replace=False)
                cmd = [
                    "dreamplan",
                    "run",
                    f"put the {COLOURS[a]} block on the {COLOURS[b]} block",
                    "--scene",
                    str(scene),
                    "--yes",
                    "--json",
                    "--out",
                    str(Path(tmp) / f"run-{seed}"),
                    "--force",
                ]
                if args.model:
                    cmd += ["--model", args.model]
                r = subprocess.run(cmd, capture_output=True, text=True)
                done += r.returncode == 0
                asked += r.returncode == 3
            print(f"{name:30s} done {done}/{len(seeds)}, stopped for clarification {asked}", flush=True)


if __name__ == "__main__":
    main()
