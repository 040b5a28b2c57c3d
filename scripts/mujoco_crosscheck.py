"""Our robots beside MuJoCo (docs/mujoco.md): the same exported model, the same step, in both.

Run by scripts/mujoco-crosscheck, which installs MuJoCo into a virtual environment and builds
the coordinator. For the quadruped and the biped, from `coordinator export-mjcf`:
  (a) a passive drop: the actuators removed, the robot raised 5 cm, 5 s to fall and settle;
  (b) 10 s standing under held motors: drift of the root body and its height;
  (c) an evolved champion's motor set points (from `coordinator replay`'s CSV) replayed
      open-loop in MuJoCo's servos: the root's distance between the two over time, and
      whether both walk (the root 0.2 m forward or more, never below half its height);
and each simulator's simulated seconds per CPU second, standing and walking. It writes a
Markdown table and ends with `ours/mujoco speed: standing R1, walking R2`.
"""

import argparse
import csv
import re
import resource
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

ROBOTS = [
    # name, the job that stands on held motors, the job the champion was evolved on
    ("quadruped", "tests/jobs/quadruped-stand.toml", "scenarios/quadruped-guided.toml"),
    ("biped", "tests/jobs/biped-stand.toml", "scenarios/biped.toml"),
]


def child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def coordinator(exe, *args):
    """Runs the coordinator; its output and the CPU seconds it used."""
    before = child_cpu()
    out = subprocess.run([exe, *args], check=True, capture_output=True, text=True)
    return out.stdout, child_cpu() - before


def read_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    head = rows[0]
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(head)}


def ours(exe, job, out, seconds=None, best=None):
    """Our episode of `job` (with `best`'s champion) as columns, and our simulated seconds per
    CPU second (the CPU of a one-step replay, the set-up, taken off)."""
    args = ["replay", "--job", str(job), "--out", str(out)]
    if best:
        args += ["--best", str(best)]
    _, full = coordinator(exe, *args, *(["--seconds", str(seconds)] if seconds else []))
    cols = read_csv(out)
    # The set-up alone: a one-step replay, written beside (not over) the episode.
    one_step = [out.with_suffix(".setup.csv") if a == str(out) else a for a in args]
    _, setup = coordinator(exe, *one_step, "--steps", "1")
    simulated = cols["time"][-1]
    return cols, simulated / max(full - setup, 1e-9)


class Mujoco:
    """The exported model in MuJoCo, stepped `substeps` times per control step."""

    def __init__(self, xml_path, control_dt):
        self.m = mujoco.MjModel.from_xml_path(str(xml_path))
        self.d = mujoco.MjData(self.m)
        self.substeps = max(1, round(control_dt / self.m.opt.timestep))
        self.root = self.m.body(1).name
        self.gain = self.m.actuator_gainprm[:, 0].copy()
        self.bias = self.m.actuator_biasprm[:, :3].copy()
        mujoco.mj_forward(self.m, self.d)
        self.cpu = 0.0

    def root_xyz(self):
        return self.d.xpos[1].copy()

    def drive(self, setpoints, bounds):
        """Per actuator: the set point and torque bound; a bound of 0 turns the servo off."""
        for a in range(self.m.nu):
            on = bounds[a] > 0
            self.m.actuator_gainprm[a, 0] = self.gain[a] if on else 0.0
            self.m.actuator_biasprm[a, :3] = self.bias[a] if on else 0.0
            self.m.actuator_forcerange[a] = [-bounds[a], bounds[a]] if on else [0.0, 0.0]
            self.d.ctrl[a] = setpoints[a] if on else 0.0

    def run(self, steps, drive=None):
        """The root's path, one row per control step (and the first state)."""
        path = [self.root_xyz()]
        for k in range(steps):
            if drive:
                drive(k)
            start = time.process_time()
            for _ in range(self.substeps):
                mujoco.mj_step(self.m, self.d)
            self.cpu += time.process_time() - start
            path.append(self.root_xyz())
        return np.array(path)


def passive_model(xml_path, out_path, raise_by=0.05):
    """The model without actuators, its free root raised by `raise_by` m."""
    tree = ET.parse(xml_path)
    root = tree.getroot()
    for a in root.findall("actuator"):
        root.remove(a)
    body = root.find("worldbody/body")
    pos = [float(v) for v in body.get("pos").split()]
    pos[2] += raise_by
    body.set("pos", " ".join(repr(v) for v in pos))
    tree.write(out_path)


def passive_job(stand_job, robot_file, out_path):
    """`stand_job` with its robot replaced by `robot_file` and no fall check (it must fall)."""
    text = Path(stand_job).read_text()
    text = re.sub(r'(?m)^robot = ".*"$', f'robot = "{robot_file}"', text)
    text = re.sub(r"(?m)^fall = .*$", "", text)
    text = text.replace('name = "', 'name = "passive-', 1)
    Path(out_path).write_text(text)


def path_of(cols, root):
    return np.stack([cols[f"{root}.x"], cols[f"{root}.y"], cols[f"{root}.z"]], axis=1)


def gap(a, b):
    """Root distance between two paths: at the end, and the largest."""
    n = min(len(a), len(b))
    d = np.linalg.norm(a[:n] - b[:n], axis=1)
    return d[-1], d.max()


def walks(path, floor):
    """Forward 0.2 m or more and the root never below `floor`."""
    return path[-1, 0] - path[0, 0] >= 0.2 and path[:, 2].min() > floor


def standing(exe, name, stand_job, work, dt):
    xml = work / f"{name}.xml"
    coordinator(exe, "export-mjcf", "--job", stand_job, "--out", str(xml))
    mj = Mujoco(xml, dt)
    cols, speed = ours(exe, stand_job, work / f"{name}-stand.csv", seconds=10)
    mine = path_of(cols, mj.root)
    theirs = mj.run(len(mine) - 1)
    mj_speed = 10.0 / max(mj.cpu, 1e-9)
    drift = lambda p: np.linalg.norm(p[-1, :2] - p[0, :2])
    row = (
        f"| {name} | standing 10 s | drift {drift(mine) * 1000:.2f} mm, root z {mine[-1, 2]:.4f} m"
        f" | drift {drift(theirs) * 1000:.2f} mm, root z {theirs[-1, 2]:.4f} m"
        f" | {gap(mine, theirs)[0] * 1000:.2f} mm (most {gap(mine, theirs)[1] * 1000:.2f} mm)"
        f" | {speed:.0f} / {mj_speed:.0f} |"
    )
    return xml, mj.root, row, speed, mj_speed


def passive(exe, name, stand_job, xml, root, work, dt):
    soft = work / f"{name}-passive.xml"
    passive_model(xml, soft)
    job = work / f"{name}-passive.toml"
    # The job's other paths (none but the robot) stay as written.
    passive_job(stand_job, soft.name, job)
    cols, _ = ours(exe, job, work / f"{name}-passive.csv", seconds=5)
    mine = path_of(cols, root)
    theirs = Mujoco(soft, dt).run(len(mine) - 1)
    end, most = gap(mine, theirs)
    return (
        f"| {name} | passive drop 5 cm, 5 s | root z {mine[0, 2]:.3f} → {mine[-1, 2]:.3f} m"
        f" | root z {theirs[0, 2]:.3f} → {theirs[-1, 2]:.3f} m"
        f" | {end * 1000:.1f} mm (most {most * 1000:.1f} mm) | |"
    )


def champion(exe, name, job, best, xml, root, work, dt):
    cols, speed = ours(exe, job, work / f"{name}-walk.csv", best=best)
    mj = Mujoco(xml, dt)
    names = [mj.m.actuator(a).name for a in range(mj.m.nu)]
    setpoints = np.stack([cols[f"{n}.setpoint"] for n in names], axis=1)
    bounds = np.stack([cols[f"{n}.torque_bound"] for n in names], axis=1)
    mine = path_of(cols, root)
    theirs = mj.run(len(mine) - 1, lambda k: mj.drive(setpoints[k], bounds[k]))
    seconds = cols["time"][-1]
    floor = 0.5 * mine[0, 2]
    end, most = gap(mine, theirs)
    def verdict(p):
        fell = np.nonzero(p[:, 2] < floor)[0]
        state = f"falls at {fell[0] * dt:.1f} s" if len(fell) else "stays up"
        walked = "walks" if walks(p, floor) else "does not walk"
        return f"{p[-1, 0] - p[0, 0]:+.2f} m forward, {state}: {walked}"

    row = (
        f"| {name} | champion's set points, {seconds:.0f} s open-loop | {verdict(mine)}"
        f" | {verdict(theirs)} | {end * 1000:.0f} mm (most {most * 1000:.0f} mm)"
        f" | {speed:.0f} / {seconds / max(mj.cpu, 1e-9):.0f} |"
    )
    return row, speed, seconds / max(mj.cpu, 1e-9)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--coordinator", default="target/release/coordinator")
    p.add_argument("--work", default="target/mujoco-crosscheck")
    p.add_argument("--best-quadruped", default="scenarios/results/quadruped-guided-seed1.best.toml")
    p.add_argument("--best-biped", default="scenarios/results/biped-seed1.best.toml")
    p.add_argument("--out", default="target/mujoco-crosscheck/crosscheck.md")
    a = p.parse_args()
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    dt = 1.0 / 30.0
    best = {"quadruped": a.best_quadruped, "biped": a.best_biped}
    lines = [
        f"MuJoCo {mujoco.__version__}, one thread, the exported model and the job's physics step"
        " in both (2 substeps of 1/60 s per 1/30-s control step).",
        "",
        "| robot | test | ours | MuJoCo | root apart at the end | simulated s per CPU s, ours / MuJoCo |",
        "|---|---|---|---|---|---:|",
    ]
    speeds = {"standing": [], "walking": []}
    for name, stand_job, job in ROBOTS:
        xml, root, row, s_ours, s_mj = standing(a.coordinator, name, stand_job, work, dt)
        speeds["standing"].append(s_ours / s_mj)
        lines.append(passive(a.coordinator, name, stand_job, xml, root, work, dt))
        lines.append(row)
        if best[name]:
            row, w_ours, w_mj = champion(a.coordinator, name, job, best[name], xml, root, work, dt)
            lines.append(row)
            if name == "biped":
                speeds["walking"].append(w_ours / w_mj)
        print("\n".join(lines[-3:]), flush=True)
    biped = lambda k: speeds[k][-1] if speeds[k] else float("nan")
    lines += ["", f"ours/mujoco speed: standing {biped('standing'):.2f}, walking {biped('walking'):.2f}"]
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
