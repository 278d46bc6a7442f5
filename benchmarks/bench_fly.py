"""Follower speed: fly() against bare JSBSim stepping, and `flightcheck fly` as a whole process.

    python benchmarks/bench_fly.py [--repeats 5]

Uses paper-case1's SCHHO plan (seed 1) smoothed into a trajectory, flown to the goal. Prints the
minimum and the range over the repeats (the machine may be shared: the minimum is the better
estimate), and the fly/bare ratio also in process CPU time, which other jobs disturb less.

Where the follower's time goes, per 50 Hz outer step on top of 4 JSBSim steps (about 19 us):
reading the state (9 property reads) about 1.2 us, the checks for divergence, crash and goal
about 0.7, the outer loop 0.5 (:func:`flightcheck.control.outer_step`, one call compiled at
install: the controller stages with their anti-windup and clamps, the terrain under the vehicle
through :func:`planner.terrain.bilinear`, and the speed), a raw log row
every other step about 0.7 (power and tracking error are worked out for all rows with numpy
after the flight), the commands and the four JSBSim steps 0.6. Set-up (model load, hover
spin-up, the reference table) 4-8 ms a flight: timed alone in each repeat and printed on its own
line, with the loop and its log (fly() less its set-up), which is what the 1.3x target is about.
`flightcheck fly` as a process: importing numpy (~70 ms), the command and JSBSim, the flight,
and its verdict, whose exact clearance walk runs in the kernel compiled at install (loading it
and checking the CPU with llvmlite ~25 ms; as Python the walk took ~60 ms for 3 400 samples).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cruise-speed", type=float, default=None,
                    help="lower the scenario's cruise speed (m/s) for a longer flight, e.g. 4 for about 5 minutes")
    args = ap.parse_args()

    from aircraft import quadx
    from flightcheck.follower import fly
    from flightcheck.smoothing import smooth
    from planner import Scenario, plan

    sc = Scenario.load("paper-case1")
    if args.cruise_speed:
        from dataclasses import replace

        sc = sc.with_(flight=replace(sc.flight, cruise_speed=args.cruise_speed))
    traj = smooth(sc, plan(sc, seed=1).waypoints).trajectory
    flight = fly(sc, traj)
    sim = flight.duration
    fdm = quadx.load(1 / 200)
    fdm["ic/h-sl-ft"] = 200.0
    fdm.run_ic()
    quadx.spin_up(fdm)
    n = int(round(sim * 200))
    run = fdm.run
    from flightcheck.follower import _heading, _reference
    from flightcheck.simulator import Simulator

    def set_up():
        # what fly() does before its loop: the model loaded and spun up at the start, the reference table
        Simulator(sc, traj.p[0], _heading(sc, traj), dt=1 / 200, substeps=4)
        _reference(traj, np.arange(int(np.ceil((traj.duration + 20.0) / 0.02)) + 1) * 0.02)

    fly_times, bare, cpu_ratio, setups = [], [], [], []
    for _ in range(args.repeats):  # interleaved, so that a busy spell hits both alike
        t = time.perf_counter()
        set_up()
        setups.append(time.perf_counter() - t)
        t, c = time.perf_counter(), time.process_time()
        fly(sc, traj)
        fly_times.append(time.perf_counter() - t)
        fly_cpu = time.process_time() - c
        t, c = time.perf_counter(), time.process_time()
        for _ in range(n):
            run()
        bare.append(time.perf_counter() - t)
        cpu_ratio.append(fly_cpu / (time.process_time() - c))
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "trajectory.csv"
        traj.write_csv(csv)
        scenario_arg = "paper-case1"
        if args.cruise_speed:  # the process must see the same scenario
            text = (Path(__file__).parent.parent / "planner" / "cases" / "paper-case1.toml").read_text()
            (Path(tmp) / "slow.toml").write_text(text.replace("[planning]", f"[flight]\ncruise_speed = {args.cruise_speed}\n\n[planning]"))
            scenario_arg = str(Path(tmp) / "slow.toml")
        procs = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "flightcheck", "fly", scenario_arg, str(csv)], check=False,
                           capture_output=True, env=dict(os.environ))
            procs.append(time.perf_counter() - t)
    f, b, p, u = min(fly_times), min(bare), min(procs), min(setups)
    loop = min(x - y for x, y in zip(fly_times, setups))  # repeat by repeat: fly() less its set-up

    def spread(xs):
        return f"{min(xs):.3f}-{max(xs):.3f}"

    print(f"flight: {sim:.1f} s simulated ({flight.end.value}), dt 1/200 s, outer loop 50 Hz, {args.repeats} repeats, "
          "minimum (range)")
    print(f"bare JSBSim stepping      {b:7.3f} s ({spread(bare)})  {sim / b:6.0f}x real time")
    print(f"fly() in process          {f:7.3f} s ({spread(fly_times)})  {sim / f:6.0f}x real time  ({f / b:.2f}x bare; "
          f"CPU time {min(cpu_ratio):.2f}x, range {spread(cpu_ratio)})")
    print(f"  of which set-up           {u:7.3f} s ({spread(setups)})  (model load and spin-up, reference table; "
          f"timed alone)")
    print(f"  the loop and its log      {loop:7.3f} s                  ({loop / b:.2f}x bare: fly() less its set-up, "
          f"repeat by repeat)")
    print(f"`flightcheck fly` process {p:7.3f} s ({spread(procs)})  {sim / p:6.0f}x real time")

if __name__ == "__main__":
    main()
