"""ispace.Scenario and ispace.sim against the CLI, and Python middlewares against the
Rust ones."""

import json
import math
import subprocess

import numpy as np
import pytest

import ispace
from replay_port import Replay


def cli_j(bin_dir, tmp_path, scenario, name):
    f = tmp_path / f"{name}.toml"
    f.write_text(scenario.to_toml())
    out = tmp_path / name
    subprocess.run(
        [str(bin_dir / "ispace"), "sim", "--quiet", "--scenario", str(f), "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"path": "turn90", "network": {"rtt": "const:0.1"}},
        {"seed": 7, "network": {"extra_delay": 0.35}, "controller": {"middleware": "gsm+"}},
        {"seed": 3, "plant": {"loop": "periodic"}, "controller": {"middleware": "replay"}},
        {"seed": 4, "network": {"up": {"loss": 0.05}}},
    ],
)
def test_j_equals_the_cli_bit_for_bit(bin_dir, tmp_path, settings):
    sc = ispace.Scenario(**settings)
    run = ispace.sim(sc)
    cli = cli_j(bin_dir, tmp_path, sc, "run")
    assert run.j.hex() == float(cli["j"]).hex(), (run.j, cli["j"])
    assert (run.j1, run.j2, run.reached_goal) == (cli["j1"], cli["j2"], cli["reached_goal"])
    assert run.summary["samples"] == cli["samples"]
    assert run.summary["scenario"] == cli["scenario"]


def test_the_run_has_its_trajectory_and_packets():
    # Stop-and-wait: one sample in flight, so at most one datagram is undelivered at the end.
    run = ispace.sim(ispace.Scenario(path="turn90", plant={"loop": "stop-and-wait"}))
    tr = run.trajectory
    for k in ("t", "x", "y", "phi", "v", "omega", "distance"):
        assert tr[k].dtype == np.float64 and tr[k].shape == tr["t"].shape
    assert np.all(np.diff(tr["t"]) > 0) and tr["t"][-1] >= run.j2 - 1e-9
    p = run.packets
    n = len(p["seq"])
    assert n > 10 and all(len(p[k]) == n for k in ("direction", "send_t", "arrival_t", "dropped"))
    up = p["direction"] == 0
    arrived = ~p["dropped"]
    ctrl = run.summary["controller"]
    # Every sample the plant sent (resends included), every one the controller received,
    # every reply it sent.
    assert up.sum() == run.summary["samples"]
    assert (up & arrived).sum() == ctrl["received"] and (~up).sum() == ctrl["replies"]
    assert np.all(p["arrival_t"][arrived] >= p["send_t"][arrived])
    # Without loss at most the last reply is undelivered (the run ended first).
    assert p["dropped"].sum() <= 1


def test_lost_datagrams_are_marked_dropped():
    sc = ispace.Scenario(seed=4, plant={"loop": "stop-and-wait"}, network={"up": {"loss": 0.05}})
    run = ispace.sim(sc)
    p = run.packets
    up = p["direction"] == 0
    lost = (up & p["dropped"]).sum()
    assert lost == run.summary["samples"] - run.summary["controller"]["received"] > 0
    # Each loss the network counted, and at most one sample still on its way at the end.
    assert run.summary["network"]["up"]["dropped"]["loss"] in (lost, lost - 1)


def test_the_seed_argument_replaces_the_scenarios():
    a = ispace.sim(ispace.Scenario(seed=5))
    b = ispace.sim(seed=5)
    c = ispace.sim(seed=6)
    assert a.j == b.j and a.j != c.j


def test_from_toml_and_to_toml_round_trip(tmp_path):
    sc = ispace.Scenario(path="turn90", network={"rtt": "const:0.1"})
    f = tmp_path / "s.toml"
    f.write_text(sc.to_toml())
    assert ispace.Scenario.from_toml(f) == sc
    assert sc.to_dict()["network"]["rtt"] == "const:0.1"
    assert sc.replace(seed=9).seed == 9 and sc.replace(seed=9).to_dict()["path"] == "turn90"


class PassThrough(ispace.Middleware):
    pass


@pytest.mark.parametrize("loop", ["stop-and-wait", "periodic"])
def test_a_pass_through_python_middleware_equals_none(loop):
    for seed in (1, 2):
        sc = ispace.Scenario(seed=seed, plant={"loop": loop}, network={"extra_delay": 0.1})
        rust = ispace.sim(sc, middleware="none")
        py = ispace.sim(sc, middleware=PassThrough)
        assert py.j.hex() == rust.j.hex(), (loop, seed, py.j, rust.j)
        assert py.summary["middleware"] == "PassThrough"


def test_a_python_port_of_replay_is_within_one_percent_on_20_seeds():
    rust, py = [], []
    for seed in range(1, 21):
        # The port is of the stop-and-wait replay (no commands in flight but the held one).
        sc = ispace.Scenario(seed=seed, plant={"loop": "stop-and-wait"}, network={"extra_delay": 0.35})
        rust.append(ispace.sim(sc, middleware="replay").j)
        py.append(ispace.sim(sc, middleware=Replay).j)
    for s, (r, p) in enumerate(zip(rust, py), 1):
        assert abs(p / r - 1) < 0.01, f"seed {s}: python {p} rust {r}"
    assert abs(sum(py) / sum(rust) - 1) < 0.01


def test_the_model_helpers():
    robot = ispace.Robot()
    start = ispace.Pose(0, 0, 0)
    still = robot.predict(start, (0, 0), (0, 0), 0.5)
    assert (still.x, still.y) == (0.0, 0.0)
    moved = robot.predict(start, (0, 0), (0.3, 0), 1.0)
    assert 0.1 < moved.x < 0.31 and abs(moved.y) < 1e-6
    turned = robot.predict(start, (0, 0), (0.3, 0), 1.0, schedule=[(0.5, (0.3, 1.0))])
    assert turned.y > 1e-3
    path = ispace.Path("turn90")
    d, px, py, dist = path.nearest(*path.end())
    assert abs(d - path.length) < 1e-9 and dist < 1e-9
    assert abs(path.distance(px, py + 0.1) - 0.1) < 0.02


class Boom(ispace.Middleware):
    def handle_sample(self, now, sample):
        if sample.seq > 3:
            raise RuntimeError("boom at sample 4")
        super().handle_sample(now, sample)


class BadPose(ispace.Middleware):
    def poll_pose(self):
        return "not a pose"


def test_bad_input_raises_a_named_error_without_crashing():
    with pytest.raises(ValueError, match="nosuchkey"):
        ispace.Scenario(nosuchkey=1)
    with pytest.raises(ValueError, match="bogus"):
        ispace.Scenario(plant={"bogus": 1})
    with pytest.raises(ValueError, match="plant.period"):
        ispace.Scenario(plant={"period": -1})
    with pytest.raises(ValueError, match="plant.period: invalid type"):
        ispace.Scenario(plant={"period": [1]})
    with pytest.raises(ValueError, match="^seed: invalid"):
        ispace.Scenario(seed="x")
    with pytest.raises(ValueError, match="smith"):
        ispace.sim(middleware="smith")
    with pytest.raises(ValueError, match="nosuchfile"):
        ispace.sim(ispace.Scenario(path="nosuchfile.csv"))
    with pytest.raises(RuntimeError, match="boom at sample 4"):
        ispace.sim(middleware=Boom)
    with pytest.raises(TypeError, match="Pose"):
        ispace.sim(middleware=BadPose)
    with pytest.raises(TypeError):
        ispace.sim(middleware=3)
    # The interpreter is fine afterwards.
    assert ispace.sim(ispace.Scenario(path="turn90")).reached_goal
    assert math.isfinite(ispace.sim(middleware=PassThrough).j)


class OpenLoopPlans(ispace.Middleware):
    """Plans: the robot model from the sample with the tracker's command held, 0.6 s."""

    plans = True

    def handle_sample(self, now, sample):
        super().handle_sample(now, sample)
        self.sample = sample

    def poll_reference(self):
        s, cmd = self.sample, self._cmd
        points = [
            (self.robot.predict(s.pose, s.measured, s.applied, 0.05 * k, [(0.0, cmd)]), cmd)
            for k in range(12)
        ]
        return (0.0, 0.05, points)


class BadPlan(OpenLoopPlans):
    def poll_reference(self):
        return (0.0, 0.0, [])


def test_a_python_middleware_may_stream_plans():
    sc = ispace.Scenario(path="turn90", network={"rtt": "const:0.1"})
    run = ispace.sim(sc, middleware=OpenLoopPlans)
    c = run.summary["controller"]
    assert c["plans"] > 10 and c["plan_points"] == 12 * c["plans"]
    assert run.reached_goal
    # Without `plans = True` the same class sends plain commands.
    plain = ispace.sim(sc, middleware=type("NoPlans", (OpenLoopPlans,), {"plans": False}))
    assert plain.summary["controller"]["plans"] == 0
    with pytest.raises(ValueError, match="spacing"):
        ispace.sim(sc, middleware=BadPlan)
