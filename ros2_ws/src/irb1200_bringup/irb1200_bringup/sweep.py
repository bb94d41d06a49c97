"""`irb1200 sweep SPEC.yaml --out DIR`: hundreds of missions over a spec's axes, on Dask.

Every run is one `irb1200 mission --inprocess --no-plots` in its own process, started by a
Dask task on whichever worker the scheduler picks: a local cluster (one single-threaded
worker per core, or --workers N) without --scheduler, that cluster's workers with one. On
its host the run leases a ROS domain (and a CPU with it): an flock on a file of the domain's
number, held by the task and the mission's process, which the kernel frees when both have
gone, so no two runs alive at once on that host share a domain. The mission dies with the
task's thread (PR_SET_PDEATHSIG). What a run writes (its metrics, and its bag with
--keep-bags) comes back with the task's result, so no disk is shared; the client writes
DIR/runs/<id>/, DIR/results.csv and DIR/report.html.

A worker that dies has its runs run again elsewhere (Dask reschedules them; --retries more
times when the scheduler gives up on one, or the task raised); a run that fails (its goal
rejected, a crash, a time-out) is a row with its reason. Running the same command on the
same DIR again runs only the runs without a row.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import signal
import socket
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from datetime import datetime
from pathlib import Path

import yaml

from . import launcher, overrides, study
from .registry import graph

EVENTS = "irb1200.sweep"  # the Dask event topic the runs report their start on
DOMAINS = range(100, 233)  # ROS domains a sweep's runs lease (the tests take 0-99)
LEASE_DIR = Path(tempfile.gettempdir()) / "irb1200-ros-domains"
RUN_TIMEOUT = 900.0  # s of wall time a mission may take before it counts as failed


class DomainLease:
    """A ROS domain of DOMAINS that no other live run on this host holds, and the CPU that
    goes with it; `fd` keeps the lease for whoever inherits it."""

    def __enter__(self) -> DomainLease:
        LEASE_DIR.mkdir(mode=0o1777, exist_ok=True)
        for domain in DOMAINS:
            fd = os.open(LEASE_DIR / f"{domain}.lock", os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.fd, self.domain = fd, domain
            cpus = sorted(os.sched_getaffinity(0))
            self.cpu = cpus[(domain - DOMAINS.start) % len(cpus)]
            return self
        raise RuntimeError(f"every ROS domain {DOMAINS.start}-{DOMAINS.stop - 1} is leased on this host")

    def __exit__(self, *_) -> None:
        os.close(self.fd)


def _tar(directory: Path) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        tar.add(directory, arcname=directory.name)
    return buffer.getvalue()


def run_mission(run_id: str, argv: list[str], keep_bag: bool, timeout: float = RUN_TIMEOUT) -> dict:
    """One run, on a worker: the mission in its own process on a leased domain and CPU. Its
    metrics (and bag) and where and when it ran; a failure is a result, not an exception."""
    try:
        from distributed import get_worker

        worker = get_worker()
        address = worker.address
    except (ImportError, ValueError):
        worker, address = None, ""
    host = socket.gethostname()
    start = time.time()
    with DomainLease() as lease, tempfile.TemporaryDirectory(prefix=f"irb1200-run-{run_id}-") as scratch:
        if worker is not None:
            worker.log_event(EVENTS, {"run": run_id, "worker": address, "host": host, "domain": lease.domain})
        out = Path(scratch)
        cmd = [sys.executable, "-m", "irb1200_bringup.cli", "mission", "--inprocess", "--no-plots",
               "--bag", str(out / "bag"), "--report", str(out / "report"), *argv]
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        setup = launcher.child_setup({lease.cpu}, die_with_parent=True)  # the mission dies with the task's thread
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                pass_fds=(lease.fd,), preexec_fn=setup)
        try:
            log, _ = proc.communicate(timeout=timeout)
            reason = _last_words(log) if proc.returncode else ""
        except subprocess.TimeoutExpired:
            proc.kill()
            log, _ = proc.communicate()
            reason = f"timed out after {timeout:g} s"
        metrics_file = out / "report" / "metrics.json"
        metrics = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
        state = metrics.get("mission", {}).get("state", "failed") if proc.returncode == 0 else "failed"
        result = {"run": run_id, "state": state, "reason": reason, "exit_code": proc.returncode,
                  "metrics": metrics, "log": log[-20000:], "worker": address, "host": host,
                  "domain": lease.domain, "start": start, "wall_time_s": round(time.time() - start, 3)}
        if keep_bag and (out / "bag").is_dir():
            result["bag_tar"] = _tar(out / "bag")
    return result


def _last_words(log: str) -> str:
    """Why a mission failed: its final line naming a state, else its last line."""
    lines = [line for line in log.strip().splitlines() if line.strip()]
    for line in reversed(lines):
        if line.startswith("irb1200 mission:"):
            return line.removeprefix("irb1200 mission:").strip()
    return lines[-1][-300:] if lines else "no output"


def check_runs(spec: study.Spec, options) -> None:
    """What parse_spec cannot check alone: every run's load is one a body can have, its
    vector options complete, its --set names and types (once, against the nodes)."""
    from argparse import Namespace

    from irb1200_description.load import LoadError

    from .cell import RESERVED, true_load

    defaults = {name: None for name in ("load", "payload_mass", "payload_com", "payload_inertia")}
    for run in spec.runs:
        given = defaults | {k: v for k, v in run.options.items() if k in defaults}
        partial = {k: v for k, v in given.items() if isinstance(v, list) and None in v}
        try:
            load = true_load(Namespace(**{**given, **dict.fromkeys(partial)}))
            for name, vector in partial.items():
                full = load.com.tolist() if name == "payload_com" else load.inertia_values()
                run.options[name] = [full[i] if v is None else v for i, v in enumerate(vector)]
            true_load(Namespace(**(given | {k: run.options[k] for k in partial})))
        except LoadError as err:
            raise study.SpecError(f"run {run.id} ({_label(run)}): no body has that load: {err}") from None
        run.argv(options)  # a switch asked the wrong way round
    sets = sorted({f"{key}={json.dumps(value)}" for run in spec.runs for key, value in run.sets.items()})
    nodes = [node.name for node in graph()]
    try:
        overrides.check(sets, nodes, RESERVED)
    except overrides.OverrideError as err:
        raise study.SpecError(str(err).replace("--set ", "")) from None


def _label(run: study.Run) -> str:
    return ", ".join(f"{k}={v}" for k, v in run.values.items())


class Ledger:
    """DIR: the spec, a row per finished run (runs/<id>/row.json, with metrics.json and the bag
    beside it), results.csv made from the rows."""

    def __init__(self, out: Path, spec: study.Spec, text: str):
        self.out, self.spec = out, spec
        out.mkdir(parents=True, exist_ok=True)
        stamp = out / "spec.yaml"
        if stamp.is_file():
            held = study.parse_spec(yaml.safe_load(stamp.read_text()))
            if held.digest != spec.digest:
                raise study.SpecError(f"{out} holds another sweep's runs (its spec.yaml differs)")
        else:
            stamp.write_text(text)
        self.rows = {}
        for row_file in sorted(out.glob("runs/*/row.json")):
            row = json.loads(row_file.read_text())
            self.rows[row["run"]] = row

    def record(self, result: dict, attempts: int) -> dict:
        run = next(r for r in self.spec.runs if r.id == result["run"])
        directory = self.out / "runs" / run.id
        directory.mkdir(parents=True, exist_ok=True)
        if result.get("metrics"):
            (directory / "metrics.json").write_text(json.dumps(result["metrics"], indent=2) + "\n")
        if result.get("log"):
            (directory / "mission.log").write_text(result["log"])
        if result.get("bag_tar"):
            with tarfile.open(fileobj=io.BytesIO(result["bag_tar"])) as tar:
                tar.extractall(directory, filter="data")
        row = {"run": run.id, **run.values, "state": result["state"], "reason": result.get("reason", ""),
               "attempts": attempts, **study.figures(result.get("metrics") or {}),
               "worker": result.get("worker", ""), "host": result.get("host", ""),
               "domain": result.get("domain", ""),
               "start": datetime.fromtimestamp(result["start"]).isoformat(timespec="milliseconds")
               if result.get("start") else "", "wall_time_s": result.get("wall_time_s", "")}
        (directory / "row.json").write_text(json.dumps(row, indent=1) + "\n")
        self.rows[run.id] = row
        self.write_csv()
        return row

    def write_csv(self) -> None:
        fields = study.columns(self.spec.axes)
        tmp = self.out / "results.csv.tmp"
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fields, extrasaction="ignore")
            writer.writeheader()
            for run_id in sorted(self.rows):
                writer.writerow({k: ("" if v is None else v) for k, v in self.rows[run_id].items()})
        tmp.replace(self.out / "results.csv")


class ProgressBar:
    """Runs done, failed, running and the time left, on one line (a line per change when
    the output is not a terminal)."""

    def __init__(self, total: int, done: int, stream=sys.stderr):
        self.total, self.done, self.failed, self.stream = total, done, 0, stream
        self.running: dict[str, str] = {}  # run -> the worker it last started on
        self.workers: set[str] | None = None  # the live workers, when known
        self.started = time.monotonic()
        self.finished_here = 0
        self.tty = stream.isatty()
        self.lock = threading.Lock()
        self.last = ""

    def line(self) -> str:
        n = self.total
        filled = round(30 * self.done / n) if n else 30
        left = ""
        if self.finished_here and self.done < n:
            per_run = (time.monotonic() - self.started) / self.finished_here
            seconds = per_run * (n - self.done)
            left = f", ~{seconds / 60:.1f} min left" if seconds >= 60 else f", ~{seconds:.0f} s left"
        # a run whose worker died is queued again, not running
        running = sum(self.workers is None or w in self.workers for w in self.running.values())
        return (f"[{'#' * filled}{'.' * (30 - filled)}] {self.done}/{n} done, {self.failed} failed, "
                f"{running} running{left}")

    def show(self) -> None:
        with self.lock:
            text = self.line()
            if self.tty:
                self.stream.write("\r" + text.ljust(len(self.last)))
            elif text != self.last:
                self.stream.write(text + "\n")
            self.stream.flush()
            self.last = text

    def start(self, run_id: str, worker: str) -> None:
        self.running[run_id] = worker
        self.show()

    def live(self, workers: set[str]) -> None:
        if workers != self.workers:
            self.workers = workers
            self.show()

    def finish(self, run_id: str, failed: bool) -> None:
        self.running.pop(run_id, None)
        self.done += 1
        self.failed += failed
        self.finished_here += 1
        self.show()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


def _client(args):
    """A Dask client: on the cluster at --scheduler, else on a local one made here."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    if args.scheduler:
        return Client(args.scheduler), None
    workers = args.workers or len(os.sched_getaffinity(0))
    # a worker that dies is the sweep's to retry (--retries), not the scheduler's
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        return Client(cluster), cluster


def run_sweep(args) -> int:
    from distributed import as_completed

    path = Path(args.spec)
    try:
        text = path.read_text()
        doc = yaml.safe_load(text)
    except (OSError, yaml.YAMLError) as err:
        print(f"irb1200 sweep: cannot read {path}: {err}", file=sys.stderr)
        return 2
    try:
        options = study.mission_options()
        spec = study.parse_spec(doc, options)
        check_runs(spec, options)
        ledger = Ledger(Path(args.out), spec, text)
    except study.SpecError as err:
        print(f"irb1200 sweep: {path}: {err}", file=sys.stderr)
        return 2
    if args.retries < 0 or (args.workers is not None and args.workers < 1):
        print("irb1200 sweep: --retries must be 0 or more, --workers 1 or more", file=sys.stderr)
        return 2
    pending = [run for run in spec.runs if run.id not in ledger.rows]
    print(f"irb1200 sweep: {len(spec.runs)} runs, {len(spec.runs) - len(pending)} already done, "
          f"results in {ledger.out}", flush=True)
    progress = ProgressBar(len(spec.runs), len(spec.runs) - len(pending))
    interrupted = threading.Event()
    if pending:
        client, cluster = _client(args)
        starts: dict[str, int] = {}  # run -> the times a worker started it (a retry is a second start)

        def on_start(event) -> None:
            run_id = event[1]["run"]
            starts[run_id] = starts.get(run_id, 0) + 1
            progress.start(run_id, event[1]["worker"])

        client.subscribe_topic(EVENTS, on_start)
        previous = {sig: signal.signal(sig, lambda *_: interrupted.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            attempts = dict.fromkeys((run.id for run in pending), 0)  # submissions
            owner: dict[str, study.Run] = {}  # a future's key -> its run
            futures = as_completed()

            def submit(run: study.Run) -> None:
                attempts[run.id] += 1
                future = client.submit(run_mission, run.id, run.argv(options), args.keep_bags, pure=False,
                                       key=f"irb1200-run-{run.id}-{attempts[run.id]}-{ledger.out.name}")
                owner[future.key] = run
                futures.add(future)

            for run in pending:
                submit(run)
            progress.show()
            while not interrupted.is_set() and futures.count():
                batch = futures.next_batch(block=False) or _wait_one(futures, interrupted, client, progress)
                for future in batch:
                    run = owner.pop(future.key)
                    if future.status == "finished":
                        result = future.result()
                    elif attempts[run.id] <= args.retries:
                        submit(run)
                        continue
                    else:
                        err = future.exception()
                        result = {"run": run.id, "state": "failed", "reason": f"{type(err).__name__}: {err}"}
                    row = ledger.record(result, max(starts.get(run.id, 0), 1))
                    progress.finish(run.id, row["state"] != "succeeded")
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            progress.close()
            client.close()
            if cluster is not None:
                cluster.close()
    from irb1200_report.study import write_study

    write_study(ledger.out, spec.axes, [ledger.rows[r] for r in sorted(ledger.rows)])
    print(f"results: {ledger.out / 'results.csv'}\nreport: {ledger.out / 'report.html'}")
    if interrupted.is_set():
        print("irb1200 sweep: interrupted (run the same command again to continue)", file=sys.stderr)
        return 130
    failed = sum(row["state"] != "succeeded" for row in ledger.rows.values())
    return 1 if failed else 0


def _wait_one(futures, interrupted: threading.Event, client, progress: ProgressBar, poll: float = 0.5) -> list:
    """The next finished futures, waiting in short steps so a signal is seen; meanwhile the
    progress line learns which workers are alive."""
    while not interrupted.is_set():
        if futures.has_ready():
            return futures.next_batch(block=False)
        progress.live(set(client.scheduler_info(n_workers=-1)["workers"]))
        time.sleep(poll)
    return []


def add_commands(commands) -> None:
    parser = commands.add_parser("sweep", help="run a study's missions over a spec's axes on Dask "
                                 "(a local cluster, or --scheduler's)")
    parser.add_argument("spec", help="the study's YAML: base options, grid axes, random axes")
    parser.add_argument("--out", required=True, help="directory for results.csv, report.html and each run's files "
                        "(running again continues where it stopped)")
    parser.add_argument("--scheduler", help="a Dask scheduler's address (tcp://HOST:PORT); default: a local cluster")
    parser.add_argument("--workers", type=int, help="local workers (default: one per core)")
    parser.add_argument("--keep-bags", action="store_true", help="bring each run's bag back to DIR/runs/<id>/bag")
    parser.add_argument("--retries", type=int, default=2, help="times a run whose worker died or that raised is "
                        "run again (default 2)")
    parser.set_defaults(func=run_sweep)

