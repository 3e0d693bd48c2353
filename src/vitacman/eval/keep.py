"""`vitacman-eval eval=keep`: what `eval=compare` reads of a chain's run, small enough to commit
beside the docs, so that a later lever is paired with this run without running it again.

For each seed and stage of `eval.run` (the parent of its `seed<N>/` folders, as
`vitacman-demo` writes them): the stage's per_sample.csv, or for a study (`select_<method>`)
its study.json and its chosen trial's per_sample.csv, written under `eval.dest` at the same
relative paths, each per_sample.csv gzip-compressed (`per_sample.csv.gz`, every row and
column), then `kept.json` (the run and the files), which marks a finished tree. A study's
study.json is written after its trial's file, so it never points at a missing one. Gzip is
written without a time stamp: keeping a run twice gives the same content, and on one zlib build
the same bytes. `eval=compare` reads the kept tree as it reads the run. A `dest` that holds
files but no kept.json (another run, say) is refused.
"""

from __future__ import annotations

import gzip
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.eval.compare import stage_per_sample

KEPT = "kept.json"  # written last: the tree is finished


def keep_run(run: Path, dest: Path, seeds: Sequence[int], stages: Sequence[str]) -> list[Path]:
    """Write the kept files of `run` under `dest` (see the module docstring); their paths,
    kept.json last."""
    run, dest = Path(run), Path(dest)
    if run.resolve() == dest.resolve():
        raise ValueError(f"eval.dest={dest} is the run itself")
    if dest.is_dir() and any(dest.iterdir()) and not (dest / KEPT).is_file():
        raise ValueError(f"eval.dest={dest} holds files but no {KEPT}: not a kept tree "
                         "(choose an empty or new folder)")
    written = []
    for seed in seeds:
        for stage in stages:
            source, _ = stage_per_sample(run, seed, stage)
            relative = source.relative_to(run)
            data = source.read_bytes()
            if source.suffix != ".gz":
                data = gzip.compress(data, compresslevel=9, mtime=0)
                relative = relative.with_name(relative.name + ".gz")
            written.append(write_bytes_atomic(dest / relative, data))
            study = run / f"seed{seed}" / stage / "study.json"
            if study.is_file():
                written.append(write_bytes_atomic(dest / study.relative_to(run),
                                                  study.read_bytes()))
    listing = {"run": str(run), "seeds": [int(s) for s in seeds], "stages": list(stages),
               "files": [f.relative_to(dest).as_posix() for f in written]}
    written.append(write_json_atomic(dest / KEPT, listing))
    return written


def run_eval(cfg: DictConfig, out_dir: Path) -> str:
    """Keep `eval.run`'s stages in `eval.dest` (nothing in `out_dir`)."""
    e = cfg.eval
    for key in ("run", "dest"):
        if not e.get(key):
            raise ValueError(f"eval.{key} is not set (eval=keep eval.run=<run folder> "
                             f"eval.dest=<folder>)")
    if not Path(e.run).is_dir():
        raise FileNotFoundError(f"eval.run={e.run}: not a run folder (the parent of its "
                                f"seed<N>/ folders)")
    files = keep_run(Path(e.run), Path(e.dest), [int(s) for s in e.seeds],
                     [str(s) for s in e.stages])
    size = sum(f.stat().st_size for f in files)
    return f"eval=keep: {len(files)} files, {size / 1024:.0f} KiB, in {e.dest}"
