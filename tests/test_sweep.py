"""`irb1200 sweep` and `irb1200 mission --set`: the spec's runs and what is refused (pure), the
mission's parameters from --set, a local sweep and a hand-started two-worker Dask cluster
with a worker killed mid-sweep (slow)."""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import pytest
import yaml
from conftest import IRB1200, free_port, next_domain
from irb1200_bringup import study

OPTIONS = study.mission_options()


def runs_of(doc: dict) -> list[study.Run]:
    return study.parse_spec(doc, OPTIONS).runs


def test_options_come_from_the_mission_parser():
    """The sweep's options are the mission's own, files and process layout aside."""
    assert {"controller", "payload_mass", "payload_com", "payload_inertia", "payload_model", "belt_friction",
            "real_time_factor", "view"} <= set(OPTIONS)
    assert not {"bag", "report", "log_dir", "inprocess", "set", "plots"} & set(OPTIONS)
    assert OPTIONS["payload_com"].components == ("payload_com_x", "payload_com_y", "payload_com_z")
    assert OPTIONS["payload_inertia"].components[0] == "payload_inertia_ixx"
    assert OPTIONS["controller"].choices == ("angle", "rate", "torque")


def test_grid_is_the_cartesian_product_and_node_axes_are_sets():
    runs = runs_of({
        "base": {"controller": "torque", "set": {"joint_controller.kp": 1600}},
        "grid": {"payload_mass": [1.0, 2.6, 4.0], "belt_friction": [0.1, 0.5],
                 "encoder_quantizer.resolution_deg": [0.05, 0.1]},
    })
    assert len(runs) == 12 and [r.id for r in runs] == [f"{i:04d}" for i in range(12)]
    assert {(r.values["payload_mass"], r.values["belt_friction"], r.values["encoder_quantizer.resolution_deg"])
            for r in runs} == {(m, f, e) for m in (1.0, 2.6, 4.0) for f in (0.1, 0.5) for e in (0.05, 0.1)}
    run = runs[0]
    assert run.options == {"controller": "torque", "payload_mass": 1.0, "belt_friction": 0.1}
    assert run.sets == {"joint_controller.kp": 1600, "encoder_quantizer.resolution_deg": 0.05}
    argv = run.argv(OPTIONS)
    assert argv[:2] == ["--controller", "torque"] and "--payload-mass" in argv
    assert argv[argv.index("--payload-mass") + 1] == "1.0"
    assert ["--set", "joint_controller.kp=1600"] == argv[-4:-2]


def test_the_example_study_is_sixteen_runs_of_the_config_loads():
    from irb1200_description import params as params_mod

    doc = yaml.safe_load((Path(__file__).resolve().parents[1] / "examples" / "encoder_study.yaml").read_text())
    runs = runs_of(doc)
    assert len(runs) == 16
    assert {r.options["load"] for r in runs} == {"workpiece", *params_mod.load().payload.example_loads}
    assert {r.sets["encoder_quantizer.resolution_deg"] for r in runs} == {0.01, 0.05, 0.1, 0.5}


def test_random_axes_are_drawn_from_the_seed_at_every_grid_point():
    doc = {"grid": {"payload_mass": [1.0, 2.0]},
           "random": {"runs": 5, "seed": 7, "axes": {"payload_com_z": {"uniform": [0.03, 0.09]}}}}
    runs = runs_of(doc)
    assert len(runs) == 10
    draws = [r.values["payload_com_z"] for r in runs]
    assert draws[:5] == draws[5:] and len(set(draws[:5])) == 5
    assert all(0.03 <= z <= 0.09 for z in draws)
    assert draws == [r.values["payload_com_z"] for r in runs_of(doc)]  # the same seed, the same draws
    assert runs[0].options["payload_com"] == [None, None, draws[0]]  # the rest from the config (check_runs)


@pytest.mark.parametrize("doc, reason", [
    ({"grid": {"payload_mass": [1.0]}, "runs": 3}, "unknown key(s) runs"),
    ({"grid": {"payload_mas": [1.0]}}, "axis payload_mas: no such option"),
    ({"grid": {"payload_mass": [float("nan")]}}, "axis payload_mass: nan is not a finite number"),
    ({"grid": {"payload_mass": []}}, "grid.payload_mass: a non-empty list"),
    ({"grid": {"controller": ["torque", "hybrid"]}}, "'hybrid' is not one of angle, rate, torque"),
    ({"grid": {"payload_com": [[0.0, 0.0]]}}, "payload_com: 3 numbers"),
    ({"base": {"belt_friction": "rough"}}, "base.belt_friction: 'rough' is not a float"),
    ({"base": {"set": {"kp": 1.0}}}, "base.set.kp: a NODE.PARAM key"),
    ({"random": {"runs": 0, "axes": {"payload_mass": {"uniform": [1, 2]}}}}, "random.runs: a positive"),
    ({"random": {"runs": 2, "axes": {"payload_mass": {"uniform": [2, 1]}}}}, "low < high"),
    ({"random": {"runs": 2, "axes": {"payload_mass": {"uniform": [2, 2]}}}}, "low < high"),
    ({"random": {"runs": 2, "axes": {"payload_mass": {"normal": [2, 1]}}}}, "one of {uniform"),
    ({"grid": {"payload_mass": [1.0]}, "random": {"runs": 2, "axes": {"payload_mass": {"uniform": [1, 2]}}}},
     "both in grid and in random"),
])
def test_a_spec_is_refused_naming_the_reason(doc, reason):
    with pytest.raises(study.SpecError, match=None) as err:
        runs_of(doc)
    assert reason in str(err.value)


def test_figures_of_a_row_come_from_the_mission_metrics():
    metrics = {"grip": {"position_error_mm": 0.4, "angle_error_deg": 0.05},
               "load": {"identified": {"mass": 2.001}, "truth": {"mass": 2.0}, "mass_error_pct": 0.05,
                        "com_error_mm": [3.0, 4.0, 0.0], "moment_error_pct": [1.0, 2.0, 3.0]},
               "polish": {"force_rms_error_n": 0.03, "force_peak_n": 5.1},
               "clearance": {"pick": {"clearance_mm": 5.1}, "polish": {"clearance_mm": 2.5}},
               "mission": {"sim_time_s": 25.8, "real_time_factor": 2.0}}
    row = study.figures(metrics)
    assert row["mass_kg"] == 2.001 and row["true_mass_kg"] == 2.0 and row["com_error_mm"] == 5.0
    assert [row[f"com_error_{c}_mm"] for c in "xyz"] == [3.0, 4.0, 0.0] and row["moment_error_3_pct"] == 3.0
    assert row["clearance_min_mm"] == 2.5 and row["force_peak_n"] == 5.1
    empty = study.figures({})
    assert set(empty) == set(row) and all(v is None for v in empty.values())
    assert set(study.columns(["payload_mass"])) >= {"run", "payload_mass", "state", "reason", *row, "worker",
                                                     "host", "domain", "start", "wall_time_s"}


def test_the_study_page_plots_each_figure_against_each_numeric_axis_without_the_failed_runs(tmp_path):
    from irb1200_report.study import PLOTTED, plot_against, write_study

    axes = ["encoder_quantizer.resolution_deg", "load", "belt_friction"]
    rows = [{"run": f"{i:04d}", "encoder_quantizer.resolution_deg": step, "load": load, "belt_friction": 0.3,
             "state": "succeeded",
             "reason": "", "mass_error_pct": step * (2 if load == "heavy" else 1),
             "com_error_mm": 0.1}
            for i, (step, load) in enumerate([(s, ld) for s in (0.01, 0.05, 0.1) for ld in ("cylinder", "heavy")])]
    rows.append({"run": "0006", "encoder_quantizer.resolution_deg": 0.5, "load": "heavy", "belt_friction": 0.3,
                 "state": "failed", "reason": "tool <away> from the pick pose", "mass_error_pct": 9.9,
                 "com_error_mm": ""})
    page = write_study(tmp_path, axes, rows).read_text(encoding="utf-8")
    plots = sorted(path.name for path in (tmp_path / "plots").iterdir())
    # the numeric axis with several values only (load names are not one, one friction is no
    # axis to plot against); the figures some succeeded row has
    assert plots == ["com_error_mm-vs-encoder_quantizer.resolution_deg.png",
                     "mass_error_pct-vs-encoder_quantizer.resolution_deg.png"]
    assert "7 runs, 6 succeeded, 1 failed" in page and page.count("<tr>") == 8
    assert "tool &lt;away&gt; from the pick pose" in page  # the table escapes what it shows
    failed_only = [r for r in rows if r["state"] == "failed"]
    assert not plot_against("encoder_quantizer.resolution_deg", "mass_error_pct", axes, failed_only,
                            tmp_path / "none.png")
    assert set(PLOTTED) >= {"mass_error_pct", "com_error_mm"}


def run_cli(*args, timeout=120, env=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               **(env or {}))
    return subprocess.run([IRB1200, *args], capture_output=True, text=True, timeout=timeout, env=env)


def test_a_domain_lease_lasts_while_any_holder_keeps_it_open(tmp_path, monkeypatch):
    """Leases are flock()s: a domain another holder has is passed over, each lease takes the
    CPU that goes with its domain, and a lease lives on in whoever inherited its descriptor
    (the mission's process) and ends with the last of them."""
    from irb1200_bringup import sweep

    monkeypatch.setattr(sweep, "LEASE_DIR", tmp_path)
    monkeypatch.setattr(sweep, "DOMAINS", range(100, 104))
    cpus = sorted(os.sched_getaffinity(0))
    other = os.open(tmp_path / "100.lock", os.O_RDWR | os.O_CREAT)  # another sweep's run on this host
    fcntl.flock(other, fcntl.LOCK_EX)
    with sweep.DomainLease() as first:
        assert (first.domain, first.cpu) == (101, cpus[1 % len(cpus)])
        inherited = os.dup(first.fd)  # as the mission's process holds it
    with sweep.DomainLease() as second, sweep.DomainLease() as third:
        assert (second.domain, third.domain) == (102, 103) and second.cpu == cpus[2 % len(cpus)]
        with pytest.raises(RuntimeError, match="every ROS domain 100-103 is leased on this host"):
            sweep.DomainLease().__enter__()
    os.close(inherited)
    with sweep.DomainLease() as again:
        assert again.domain == 101
    os.close(other)
    with sweep.DomainLease() as freed:
        assert freed.domain == 100


def test_a_failed_runs_reason_is_the_missions_last_word():
    from irb1200_bringup.sweep import _last_words

    log = ("irb1200 mission: pick running\n[INFO] a node\n"
           "irb1200 mission: failed: grip 1.11 mm from the pick pose\n[INFO] shutting down\n\n")
    assert _last_words(log) == "failed: grip 1.11 mm from the pick pose"
    assert _last_words("starting\nKilled\n") == "Killed"
    assert _last_words(" \n") == "no output"


def test_the_ledger_keeps_a_row_per_run_in_run_order_and_refuses_another_sweeps_dir(tmp_path):
    from irb1200_bringup.sweep import Ledger

    doc = {"grid": {"payload_mass": [1.0, 2.0]}}
    text = yaml.safe_dump(doc)
    ledger = Ledger(tmp_path, study.parse_spec(doc, OPTIONS), text)
    common = {"reason": "", "metrics": {}, "log": "the log", "worker": "tcp://w", "host": "h", "start": 1.8e9}
    ledger.record({**common, "run": "0001", "state": "failed", "reason": "timed out", "domain": 101,
                   "wall_time_s": 900.0}, attempts=2)
    ledger.record({**common, "run": "0000", "state": "succeeded", "domain": 100, "wall_time_s": 40.5}, attempts=1)
    rows = rows_of(tmp_path)
    assert [(r["run"], r["payload_mass"], r["state"], r["reason"], r["attempts"], r["domain"]) for r in rows] == [
        ("0000", "1.0", "succeeded", "", "1", "100"), ("0001", "2.0", "failed", "timed out", "2", "101")]
    assert (tmp_path / "runs" / "0001" / "mission.log").read_text() == "the log"
    assert Ledger(tmp_path, study.parse_spec(doc, OPTIONS), text).rows == ledger.rows  # continued, not redone
    other = {"grid": {"payload_mass": [1.0, 3.0]}}
    with pytest.raises(study.SpecError, match="holds another sweep's runs"):
        Ledger(tmp_path, study.parse_spec(other, OPTIONS), yaml.safe_dump(other))


def test_the_progress_line_counts_runs_on_live_workers_and_the_time_left(monkeypatch):
    from types import SimpleNamespace

    from irb1200_bringup import sweep

    now = [1000.0]  # the bar's clock, not the machine's: the time left is the same anywhere
    monkeypatch.setattr(sweep, "time", SimpleNamespace(monotonic=lambda: now[0]))
    stream = io.StringIO()
    bar = sweep.ProgressBar(10, 2, stream)  # two runs done before this sweep started
    for run, worker in (("0002", "w1"), ("0003", "w2"), ("0004", "w1"), ("0005", "w2")):
        bar.start(run, worker)
    bar.finish("0002", failed=False)
    bar.finish("0003", failed=True)
    now[0] += 60.0  # two runs in 60 s here: 30 s a run, six to go
    assert bar.line() == f"[{'#' * 12}{'.' * 18}] 4/10 done, 1 failed, 2 running, ~3.0 min left"
    bar.live({"w1"})  # w2 died: its run is queued again, not running
    assert bar.line().endswith("4/10 done, 1 failed, 1 running, ~3.0 min left")
    lines = stream.getvalue().splitlines()  # not a terminal: a line per change
    assert len(lines) == len(set(lines)) and lines[-1] == bar.line()


@pytest.mark.cli
@pytest.mark.parametrize("setting, reason", [
    ("nobody.kp=1", "no node 'nobody' in this graph"),
    ("joint_controller.kq=1", "joint_controller has no parameter 'kq'"),
    ("joint_controller.kp=stiff", "--set joint_controller.kp is a double, got 'stiff'"),
    ("joint_controller.kp=.nan", "must be finite"),
    ("encoder_quantizer.resolution_deg", "is not NODE.PARAM=VALUE"),
    ("plant_simulator.belt_friction=0.2", "use --belt-friction for it"),
    # what every segment of a mission names, or the sequencer sets at every segment
    ("joint_controller.law=rate", "use --controller for it"),
    ("joint_controller.payload_mass=2.0", "use --payload-model for it"),
    ("joint_controller.rate_gain=80", "tasks.rate_gain in the config"),
])
def test_mission_set_is_checked_before_anything_starts(tmp_path, setting, reason):
    result = run_cli("mission", "--inprocess", "--bag", str(tmp_path / "bag"), "--set", setting)
    assert result.returncode == 2, result.stdout + result.stderr
    assert reason in result.stderr
    assert not (tmp_path / "bag").exists()  # nothing started, nothing recorded


@pytest.mark.cli
@pytest.mark.parametrize("doc, reason", [
    ({"grid": {"payload_mass": [1.0, -2.0]}}, "run 0001 (payload_mass=-2.0): no body has that load"),
    ({"grid": {"payload_inertia_ixx": [0.1]}}, "no body has that load"),
    ({"grid": {"joint_controller.kq": [1.0]}}, "joint_controller has no parameter 'kq'"),
    ({"grid": {"encoder_quantizer.resolution_deg": ["fine"]}}, "resolution_deg is a double, got 'fine'"),
    ({"grid": {"payload_mass": [float("nan")]}}, "is not a finite number"),
])
def test_sweep_refuses_a_spec_before_any_run(tmp_path, doc, reason):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(doc))
    result = run_cli("sweep", str(spec), "--out", str(tmp_path / "out"))
    assert result.returncode == 2, result.stdout + result.stderr
    assert reason in result.stderr
    assert not (tmp_path / "out" / "runs").exists()


def rows_of(out) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def compared(metrics: dict) -> dict:
    """A mission's metrics less what the wall clock decides."""
    mission = {k: v for k, v in metrics["mission"].items() if k not in ("wall_time_s", "real_time_factor")}
    return {**metrics, "mission": mission}


@pytest.mark.slow
@pytest.mark.cli
def test_local_sweep_keeps_bags_and_continues_where_it_stopped(tmp_path):
    """No --scheduler: a local cluster, a worker per core. Two runs, their bags brought back:
    0.05 deg encoders, and 0.5 deg ones, with which the grip misses the pick pose by more
    than the sequencer allows — a failed run is a row with its reason, and the sweep says so
    in its exit code. The same command again on the same DIR runs nothing; another spec on
    it is refused."""
    from irb1200_bag.reader import Bag

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({"base": {"controller": "torque"},
                                    "grid": {"encoder_quantizer.resolution_deg": [0.05, 0.5]}}))
    out = tmp_path / "out"
    first = run_cli("sweep", str(spec), "--out", str(out), "--keep-bags", timeout=1200)
    assert first.returncode == 1, first.stdout + first.stderr  # a run failed
    rows = rows_of(out)
    assert [(r["run"], r["state"], r["encoder_quantizer.resolution_deg"]) for r in rows] == [
        ("0000", "succeeded", "0.05"), ("0001", "failed", "0.5")]
    assert "from the pick pose" in rows[1]["reason"] and rows[1]["mass_kg"] == ""
    assert abs(float(rows[0]["mass_error_pct"])) < 0.5
    for row in rows:
        assert Bag(out / "runs" / row["run"] / "bag").info.message_count > 1000
        metrics = json.loads((out / "runs" / row["run"] / "metrics.json").read_text())
        assert metrics["mission"]["options"]["set"] == {
            "encoder_quantizer.resolution_deg": float(row["encoder_quantizer.resolution_deg"])}
    assert "2 runs, 1 succeeded, 1 failed" in (out / "report.html").read_text()
    again = run_cli("sweep", str(spec), "--out", str(out), timeout=120)
    assert again.returncode == 1 and "2 runs, 2 already done" in again.stdout, again.stdout + again.stderr
    assert rows_of(out) == rows
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({"grid": {"encoder_quantizer.resolution_deg": [0.1]}}))
    refused = run_cli("sweep", str(other), "--out", str(out), timeout=120)
    assert refused.returncode == 2 and "holds another sweep" in refused.stderr


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.cli
def test_sweep_on_a_two_worker_cluster_survives_a_killed_worker(tmp_path):
    """`dask scheduler` and two `dask worker --nthreads 1` started by hand; a 4-run sweep
    pointed at them. Both workers run missions at once, never two on one domain; one worker
    is SIGKILLed mid-sweep (a run done, two running): its mission dies with it, its run is
    run again elsewhere (a third worker joins after the kill, so the rest of the sweep still
    runs two at a time), and the sweep still ends with 4 rows. Each row's identified mass
    within 0.5 % of its axis value, and one row's metrics are those of the same mission run
    alone, to the last digit."""
    dask_bin = str(Path(sys.executable).parent / "dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = [subprocess.Popen([dask_bin, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        workers = [subprocess.Popen([dask_bin, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                     "--name", f"w{i}"], env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL) for i in range(2)]
        procs += workers
        masses = [1.0, 2.6]
        spec = tmp_path / "spec.yaml"
        spec.write_text(yaml.safe_dump({"base": {"controller": "torque"},
                                        "grid": {"payload_mass": masses,
                                                 "encoder_quantizer.resolution_deg": [0.05, 0.1]}}))
        out = tmp_path / "out"
        sweep = subprocess.Popen([IRB1200, "sweep", str(spec), "--out", str(out), "--scheduler", address],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        procs.append(sweep)
        # kill the first worker mid-sweep, while both run missions; a third joins after it
        victim, missions = workers[0], []
        deadline = time.monotonic() + 1200
        while time.monotonic() < deadline and sweep.poll() is None:
            missions = _children(victim.pid)
            if missions and len(list(out.glob("runs/*/row.json"))) >= 1 and _children(workers[1].pid):
                break
            time.sleep(0.2)
        assert missions, "the first worker never ran a mission"
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        gone = time.monotonic() + 10
        while any(_alive(pid) for pid in missions) and time.monotonic() < gone:
            time.sleep(0.1)
        assert not any(_alive(pid) for pid in missions), "the killed worker's mission outlived it"
        procs.append(subprocess.Popen([dask_bin, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                       "--name", "w2"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        log, _ = sweep.communicate(timeout=1800)
        assert sweep.returncode == 0, log[-3000:]
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
    rows = rows_of(out)
    print("\n" + "\n".join(f"{r['run']} m={r['payload_mass']} res={r['encoder_quantizer.resolution_deg']} "
                             f"{r['state']} mass={r['mass_kg']} worker={r['worker']} domain={r['domain']} "
                             f"attempts={r['attempts']} start={r['start']} wall={r['wall_time_s']}" for r in rows))
    assert len(rows) == 4 and all(r["state"] == "succeeded" for r in rows)
    assert any(int(r["attempts"]) > 1 for r in rows), "no run was run again after its worker died"
    assert len({r["worker"] for r in rows}) >= 2
    for row in rows:
        mass = float(row["payload_mass"])
        assert abs(float(row["mass_kg"]) - mass) <= 0.005 * mass, row
    spans = [(r["run"], r["domain"], datetime.fromisoformat(r["start"]).timestamp(), float(r["wall_time_s"]))
             for r in rows]
    overlapping = [(a, b) for i, a in enumerate(spans) for b in spans[i + 1:]
                   if a[2] < b[2] + b[3] and b[2] < a[2] + a[3]]
    assert overlapping, "no two runs ran at once"
    assert all(a[1] != b[1] for a, b in overlapping), overlapping
    # one row against the same mission alone
    row = next(r for r in rows if r["payload_mass"] == "2.6" and r["encoder_quantizer.resolution_deg"] == "0.05")
    alone = tmp_path / "alone"
    result = run_cli("mission", "--inprocess", "--no-plots", "--controller", "torque", "--payload-mass", "2.6",
                     "--set", "encoder_quantizer.resolution_deg=0.05", "--bag", str(alone / "bag"),
                     "--report", str(alone / "report"), timeout=600)
    assert result.returncode == 0, result.stdout[-3000:]
    swept = json.loads((out / "runs" / row["run"] / "metrics.json").read_text())
    assert compared(swept) == compared(json.loads((alone / "report" / "metrics.json").read_text()))
