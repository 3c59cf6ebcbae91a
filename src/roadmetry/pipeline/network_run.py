# SPDX-License-Identifier: BSD-3-Clause
"""A network's surveys through the pipeline and into the network database
(``roadmetry network run MANIFEST``).

1. The manifest is read (:mod:`roadmetry.network.manifest`) and each survey's input
   checksummed; a survey the database already holds for its road and date with the same
   checksum is skipped, so a re-run finishes what failed or changed.
2. The others run as Dask tasks (:func:`run_one`), one survey a task, each worker
   reading its survey's files itself and writing its run folder under the output folder
   (a folder every worker sees); a task returns a few numbers, never the data. Without a
   cluster they run one after the other in this process.
3. As each finishes, this process adds it to the database (one transaction a survey,
   :func:`roadmetry.network.database.add_survey`), with its checksum. A survey whose input
   is bad fails alone: its error is recorded and the others land.
4. ``network_run.csv`` in the output folder lists every survey's outcome (added, replaced,
   skipped, failed and why), rewritten after each.
"""

from __future__ import annotations

import csv
import io
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from roadmetry.cluster import IN_PROCESS, cluster_client, dashboard
from roadmetry.config import RoadmetryConfig
from roadmetry.errors import InputError, RoadmetryError
from roadmetry.export import atomic_file
from roadmetry.network.database import add_survey, survey_checksums
from roadmetry.network.manifest import ManifestSurvey, input_checksum, read_manifest
from roadmetry.pipeline.orchestrator import RunInputs, run

STATUS_COLUMNS = ("line", "road", "date", "input", "status", "survey_id", "seconds",
                  "sections", "lane_km", "points", "worker", "peak_rss_mb", "input_sha256",
                  "run_folder", "error")


@dataclass
class NetworkRun:
    """What ``network run`` did: one row per survey of the manifest (``STATUS_COLUMNS``),
    the status file, and the cluster's dashboard ('' without one)."""

    rows: list[dict] = field(default_factory=list)
    status_file: Path | None = None
    dashboard: str = ""

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.rows if r["status"] == "failed"]


#: The Dask event topic a survey task reports its station windows on.
WINDOWS_TOPIC = "roadmetry-windows"


def _report_windows(name: str):
    """On a Dask worker: a function that sends (survey, windows done, in all) to the
    client as an event of :data:`WINDOWS_TOPIC`."""
    from distributed import get_worker

    worker = get_worker()
    return lambda done, total: worker.log_event(WINDOWS_TOPIC, {"survey": name, "done": done,
                                                                "total": total})


def run_one(survey: ManifestSurvey, out_dir: str, config: RoadmetryConfig, *,
            window_progress=None, on_worker: bool = False) -> dict:
    """A Dask task: one survey through the pipeline into ``out_dir`` (replaced if there).
    Returns its counts, or ``{"error": ...}`` where its input is bad (no retry helps).
    ``window_progress(done, total)`` after each station window; ``on_worker``: report
    them to the client as events instead."""
    if on_worker:
        window_progress = _report_windows(survey.name)
    t0 = time.perf_counter()
    inputs = RunInputs(survey.input, survey.path, gnss=survey.gnss, imu=survey.imu,
                       crs=survey.crs)
    try:
        if survey.sensor is not None and survey.sensor != inputs.kind:
            raise InputError(f"{survey.input}: the manifest says sensor {survey.sensor} but "
                             f"the input is {inputs.kind}; correct line {survey.line}")
        result = run(inputs, config, out_dir=out_dir, overwrite=True, client=IN_PROCESS,
                     window_progress=window_progress)
    except RoadmetryError as exc:
        return {"error": str(exc)}
    s = result.summary
    return {"seconds": round(time.perf_counter() - t0, 2), "sections": s.get("sections", 0),
            "lane_km": round(s.get("frame_length_m", 0.0) * s.get("lanes", 1) / 1000, 4),
            "points": s.get("points", 0), "worker": f"{socket.gethostname()}:{os.getpid()}",
            "peak_rss_mb": round(_peak_rss_mb(), 1)}


def _peak_rss_mb() -> float:
    """This process's peak resident memory so far, MB (the worker's, on a cluster): Linux's
    VmHWM (getrusage's maximum survives exec, so a worker started by a big process would
    report its parent's peak), elsewhere getrusage's."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024 if sys.platform != "darwin" else peak / 2**20


def _worker_config(config: RoadmetryConfig) -> RoadmetryConfig:
    """The configuration a survey task runs with: no cluster of its own, one thread a
    worker's core unless set."""
    update = {"workers": None, "scheduler": None, "threads": config.run.threads or 1}
    return config.model_copy(update={"run": config.run.model_copy(update=update)})


def _write_status(rows, path: Path) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=STATUS_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in sorted(rows, key=lambda r: r["line"]):
        w.writerow({k: r.get(k, "") for k in STATUS_COLUMNS})
    with atomic_file(path, overwrite=True) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")


def _survey_tasks(client, todo, cfg, finish, *, events: bool) -> None:
    """Every survey of ``todo`` as a task on ``client``; ``finish(row, result)`` as each
    ends (a task that failed on the cluster is recorded, not fatal)."""
    from distributed import as_completed

    token = os.urandom(4).hex()
    futures = {}
    for sv, row in todo:
        fut = client.submit(run_one, sv, row["run_folder"], cfg, pure=False, on_worker=events,
                            key=f"roadmetry-survey-{sv.name}-{token}")
        futures[fut] = row
    for fut in as_completed(list(futures), loop=client.loop):
        row = futures.pop(fut)
        try:
            result = fut.result()
        except Exception as exc:
            text = str(exc).splitlines()[0] if str(exc) else ""
            result = {"error": f"{type(exc).__name__}: {text}"}
        fut.release()
        finish(row, result)


def run_network(manifest, out_root, db, config: RoadmetryConfig, *, client=None,
                progress=None, announce=None, window_progress=None,
                busy_timeout_s: float = 600.0) -> NetworkRun:
    """The manifest's surveys into run folders under ``out_root`` and into database ``db``
    (see the module docstring). ``client``: a :class:`distributed.Client` (else
    ``run.workers`` / ``run.scheduler``, else this process). ``progress``: called with
    (surveys done, surveys in all, the last survey's row); ``window_progress`` with (a
    survey's name, its station windows done, in all) as the surveys' tasks grid them;
    ``announce`` with the cluster's dashboard address once the cluster is up."""
    surveys = read_manifest(manifest)
    out_root = Path(out_root)
    if out_root.exists() and not out_root.is_dir():
        raise InputError(f"{out_root}: is a file; give a folder for the run folders")
    out_root.mkdir(parents=True, exist_ok=True)
    status = out_root / "network_run.csv"
    held = survey_checksums(db)
    done = NetworkRun(status_file=status)
    todo = []
    for sv in surveys:
        row = {"line": sv.line, "road": sv.road, "date": sv.date, "input": str(sv.input),
               "run_folder": str(out_root / sv.name)}
        try:
            row["input_sha256"] = input_checksum(sv)
        except InputError as exc:
            done.rows.append(row | {"status": "failed", "error": str(exc)})
            continue
        if held.get((sv.road, sv.date)) == row["input_sha256"]:
            done.rows.append(row | {"status": "skipped"})
        else:
            todo.append((sv, row))
    total = len(surveys)

    def finish(row, result):
        if "error" in result:
            row |= {"status": "failed", "error": result["error"]}
        else:
            row |= result
            try:
                added = add_survey(db, row["run_folder"], road=row["road"], date=row["date"],
                                   input_sha256=row["input_sha256"],
                                   busy_timeout_s=busy_timeout_s)
                row |= {"status": "replaced" if added["replaced"] else "added",
                        "survey_id": added["survey_id"]}
            except RoadmetryError as exc:
                row |= {"status": "failed", "error": str(exc)}
        done.rows.append(row)
        _write_status(done.rows, status)
        if progress is not None:
            progress(len(done.rows), total, row)

    _write_status(done.rows, status)
    if progress is not None and done.rows:
        progress(len(done.rows), total, done.rows[-1])
    cfg = _worker_config(config)
    with cluster_client(workers=config.run.workers, scheduler=config.run.scheduler,
                        client=client) as dask_client:
        if dask_client is None:  # one after the other, each with this machine's threads
            for sv, row in todo:
                report = None if window_progress is None else \
                    (lambda d, t, name=sv.name: window_progress(name, d, t))
                finish(row, run_one(sv, row["run_folder"], config, window_progress=report))
            return done
        done.dashboard = dashboard(dask_client)
        if announce is not None:
            announce(done.dashboard)
        if window_progress is not None:
            dask_client.subscribe_topic(WINDOWS_TOPIC, lambda event: window_progress(
                event[1]["survey"], event[1]["done"], event[1]["total"]))
        try:
            _survey_tasks(dask_client, todo, cfg, finish, events=window_progress is not None)
        finally:
            if window_progress is not None:
                dask_client.unsubscribe_topic(WINDOWS_TOPIC)
    return done
