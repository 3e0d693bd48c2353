"""Cached pipeline stages: one stage = one vitacman entry point run in its own folder.

A stage runs its entry point as a subprocess (`vitacman-train <overrides>`), with the stage
folder as the Hydra run directory, so the command the report shows is exactly the command that
ran. When it finishes with every expected output present, `stage.json` records its key (a hash
of its command and of the keys of the stages it reads), its seconds and its command. A later run
with the same key reuses the folder; a different key (a changed option upstream or here), a
missing output or `force` runs it again from an empty folder. A stage killed midway leaves
`stage.pending.json` and no `stage.json`: the next run with the same key resumes in the same
folder (the entry points resume: vitacman-build skips finished shards, a training goes on from
its `checkpoints/last.ckpt`), another key clears it.
"""

from __future__ import annotations

import hashlib
import json
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from vitacman.data._atomic import write_json_atomic

DONE, PENDING = "stage.json", "stage.pending.json"


class StageFailed(RuntimeError):
    """A stage's command exited non-zero or left an expected output missing."""


@dataclass(frozen=True)
class Stage:
    """`entry_point` is a `vitacman.cli` function ("train", "eval", ...); `outputs` are paths
    relative to the stage folder that must exist afterwards; `after` the stages it reads;
    `multirun`: a Hydra sweep (`-m`, the stage folder is its sweep folder), e.g. a study."""

    name: str
    entry_point: str
    overrides: tuple[str, ...]
    outputs: tuple[str, ...]
    after: tuple[str, ...] = ()
    title: str = ""
    multirun: bool = False


@dataclass
class StageRecord:
    name: str
    title: str
    folder: Path
    key: str
    command: str
    seconds: float
    reused: bool
    outputs: dict[str, Path] = field(default_factory=dict)


def command_line(stage: Stage, folder: Path, extra: Sequence[str] = ()) -> list[str]:
    """The shell form of the stage's command (what a user would type); `extra`: overrides
    added to this run only (a resumed training's checkpoint), not part of its key."""
    if stage.multirun:
        return [f"vitacman-{stage.entry_point}", "-m", *stage.overrides, *extra,
                f"hydra.sweep.dir={folder}"]
    return [f"vitacman-{stage.entry_point}", *stage.overrides, *extra,
            f"hydra.run.dir={folder}"]


def resume_overrides(stage: Stage, folder: Path) -> list[str]:
    """What a killed stage needs to go on where it stopped: a training its last checkpoint
    (Lightning writes it atomically each epoch), so it does not start again from epoch 0."""
    last = folder / "checkpoints" / "last.ckpt"
    if stage.entry_point == "train" and last.is_file():
        return [f"ckpt_path={last}"]
    return []


def stage_key(stage: Stage, upstream: Mapping[str, str]) -> str:
    payload = {"entry_point": stage.entry_point, "overrides": list(stage.overrides),
               "outputs": list(stage.outputs),
               "after": {name: upstream[name] for name in stage.after}}
    if stage.multirun:
        payload["multirun"] = True
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _finished(folder: Path, key: str, outputs: Sequence[str]) -> dict | None:
    done = folder / DONE
    if not done.is_file():
        return None
    record = json.loads(done.read_text())
    if record.get("key") != key or not all((folder / o).exists() for o in outputs):
        return None
    return record


# entry point (`vitacman-<name>`) -> its function in vitacman.cli
CLI_FUNCTIONS = {"assets": "assets", "build": "build", "train": "train", "eval": "evaluate",
                 "infer": "infer"}


def _python_command(stage: Stage, folder: Path, extra: Sequence[str] = ()) -> list[str]:
    """The same command as `command_line`, run by this interpreter (no PATH lookup)."""
    function = CLI_FUNCTIONS[stage.entry_point]
    program = (f"import sys; sys.argv[0] = 'vitacman-{stage.entry_point}'; "
               f"from vitacman.cli import {function}; {function}()")
    return [sys.executable, "-c", program, *command_line(stage, folder, extra)[1:]]


LOG = "stage.log"
#: lines of a quiet stage's log shown when it fails
TAIL_LINES = 15


def _tail(path: Path, lines: int = TAIL_LINES) -> list[str]:
    """The last non-empty lines of a log (a progress bar's carriage returns end lines too)."""
    if not path.is_file():
        return []
    text = path.read_text(errors="replace").replace("\r", "\n")
    return [line for line in text.splitlines() if line.strip()][-lines:]


def run_stage(stage: Stage, root: Path, upstream: Mapping[str, str], force: bool = False,
              log=print, quiet: bool = False) -> StageRecord:
    """Run (or reuse) one stage in `root/<name>`; StageFailed when it does not finish.
    `quiet`: the entry point's output goes to `<folder>/stage.log` (its last lines are in the
    error when it fails) instead of the console."""
    folder = Path(root) / stage.name
    key = stage_key(stage, upstream)
    outputs = {o: folder / o for o in stage.outputs}
    done = None if force else _finished(folder, key, stage.outputs)
    if done is not None:
        log(f"  reused ({done['seconds']:.0f} s when it ran): {folder}")
        return StageRecord(stage.name, stage.title, folder, key,
                           shlex.join(command_line(stage, folder)), done["seconds"], True, outputs)
    pending = folder / PENDING
    resumable = (not force and pending.is_file()
                 and json.loads(pending.read_text()).get("key") == key)
    if folder.exists() and not resumable:
        shutil.rmtree(folder)
    extra = resume_overrides(stage, folder) if resumable else []
    shown = shlex.join(command_line(stage, folder, extra))
    folder.mkdir(parents=True, exist_ok=True)
    write_json_atomic(pending, {"key": key, "command": shown})
    log(f"  $ {shown}")
    start = time.perf_counter()
    if quiet:
        log(f"  (output in {folder / LOG})")
        with open(folder / LOG, "w") as out:
            code = subprocess.call(_python_command(stage, folder, extra), stdout=out,
                                   stderr=subprocess.STDOUT)
    else:
        code = subprocess.call(_python_command(stage, folder, extra))
    seconds = time.perf_counter() - start
    if code != 0:
        tail = "".join(f"\n    {line}" for line in _tail(folder / LOG)) if quiet else ""
        raise StageFailed(f"stage {stage.name} failed (exit {code}) after {seconds:.0f} s; "
                          f"its folder: {folder}{tail}")
    missing = [str(p) for p in outputs.values() if not p.exists()]
    if missing:
        raise StageFailed(f"stage {stage.name} finished but did not write {missing}")
    write_json_atomic(folder / DONE, {"key": key, "command": shown, "seconds": seconds,
                                      "outputs": sorted(stage.outputs)})
    pending.unlink()
    return StageRecord(stage.name, stage.title, folder, key, shown, seconds, False, outputs)
