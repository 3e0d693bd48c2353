"""The end-to-end demo: cached stages (each a vitacman entry point) and the report."""

from vitacman.demo.pipeline import DemoResult, demo_stages, run_demo
from vitacman.demo.stages import Stage, StageFailed, StageRecord, run_stage

__all__ = ["DemoResult", "Stage", "StageFailed", "StageRecord", "demo_stages", "run_demo",
           "run_stage"]
