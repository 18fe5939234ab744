#!/usr/bin/env python
"""Export finished run directories into a results set (``results/<set>/``), for runs made with
plain ``uav-hier train`` rather than ``uav-hier reproduce`` (which exports its own jobs).

    python scripts/export_runs.py results/<set> --commit <sha> --name <set> RUN_DIR [RUN_DIR ...]

Each run becomes ``runs/<run dir name>/`` (config, meta with the commit and the command, binned
learning curve, evaluation rows); ``uav-hier figures results/<set>`` then draws from the set alone.
"""

from __future__ import annotations

import argparse
import datetime
from pathlib import Path

from omegaconf import OmegaConf

from hetnet_uav.analysis.results import export_run, read_set, write_set


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--commit", required=True, help="the commit the runs were made at")
    ap.add_argument("--name", default=None)
    ap.add_argument("--note", default="", help="one line on how the runs were made")
    ap.add_argument("--command", default="", help="the command the runs were made with (figure footers)")
    a = ap.parse_args()
    data = read_set(a.results) if (a.results / "results_set.json").is_file() else {}
    data.update({"name": a.name or a.results.name, "commit": a.commit, "note": a.note, "command": a.command})
    write_set(a.results, data)
    for run in a.runs:
        cfg = OmegaConf.load(run / "run_config.yaml")
        over = [f"method={cfg.method.name}", f"seed={cfg.seed}", f"train={cfg.train.profile}"]
        extra = OmegaConf.to_container(cfg).get("hydra_overrides") if "hydra_overrides" in cfg else None
        # the run's finish: its evaluation file's modification time (job_status.json records no date)
        finished = datetime.datetime.fromtimestamp((run / "eval.csv").stat().st_mtime, datetime.timezone.utc)
        prov = {"commit": a.commit, "command": "uav-hier train " + " ".join(over + (extra or [])),
                "overrides": over, "finished": finished.isoformat(timespec="seconds")}
        export_run(run, a.results / "runs" / run.name, provenance=prov)
        print("exported", run.name)


if __name__ == "__main__":
    main()
