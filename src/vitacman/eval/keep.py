"""`vitacman-eval eval=keep`: what `eval=compare` reads of a chain's run, small enough to commit
beside the docs, so that a later lever is paired with this run without running it again.

For each seed and stage of `eval.run` (the parent of its `seed<N>/` folders, as
`vitacman-demo` writes them): the stage's per_sample.csv, or for a study (`select_<method>`)
its study.json and its chosen trial's per_sample.csv, written under `eval.dest` at the same
relative paths, each per_sample.csv gzip-compressed (`per_sample.csv.gz`, every row and
column). The bytes do not depend on when it runs (gzip without a time stamp), so keeping a run
twice gives the same files; `eval=compare` reads the kept tree as it reads the run.
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from vitacman.data._atomic import write_bytes_atomic
from vitacman.eval.compare import stage_per_sample


def keep_run(run: Path, dest: Path, seeds: Sequence[int], stages: Sequence[str]) -> list[Path]:
    """Write the kept files of `run` under `dest` (see the module docstring); their paths."""
    run, dest = Path(run), Path(dest)
    if run.resolve() == dest.resolve():
        raise ValueError(f"eval.dest={dest} is the run itself")
    written = []
    for seed in seeds:
        for stage in stages:
            source, _ = stage_per_sample(run, seed, stage)
            relative = source.relative_to(run)
            study = run / f"seed{seed}" / stage / "study.json"
            if study.is_file():
                target = dest / study.relative_to(run)
                write_bytes_atomic(target, study.read_bytes())
                written.append(target)
            data = source.read_bytes()
            if source.suffix != ".gz":
                data = gzip.compress(data, compresslevel=9, mtime=0)
                relative = relative.with_name(relative.name + ".gz")
            write_bytes_atomic(dest / relative, data)
            written.append(dest / relative)
    return written


def run_eval(cfg: DictConfig, out_dir: Path) -> str:
    """Keep `eval.run`'s stages in `eval.dest`; keep.json (the files) in `out_dir`."""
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
    out_dir.mkdir(parents=True, exist_ok=True)
    listing = {"run": str(e.run), "dest": str(e.dest), "files": [str(f) for f in files]}
    write_bytes_atomic(out_dir / "keep.json", json.dumps(listing, indent=1).encode())
    size = sum(f.stat().st_size for f in files)
    return f"eval=keep: {len(files)} files, {size / 1024:.0f} KiB, in {e.dest}"
