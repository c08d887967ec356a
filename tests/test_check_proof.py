"""`toldesign check-proof`: every proof the prover writes is confirmed by Codac and mpmath's
iv, and each altered one is refused, naming what fails; and the command lines of `prove`
and `check-proof` (exit codes, JSON, refusals)."""

import copy
import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import random_robot

from toldesign import load_problem
from toldesign.analysis.check_proof import check_proof
from toldesign.app.cli import cli
from toldesign.synthesis.prove import Partition, prove

PAPER = ["-t", "q1=0.318081mm", "-t", "q2=0.318081mm", "-t", "q3=0.318081mm",
         "-t", "q4=3.18081mrad", "-t", "q5=3.18081mrad", "-t", "q6=3.18081mrad"]


@pytest.fixture(scope="module")
def paper_proof():
    """The paper's Table I k = 0.1 allocation x 0.995, proved to a gap of 1e-3."""
    problem = load_problem("benhabib1987")
    t = np.array([0.319679e-3] * 3 + [3.19679e-3] * 3) * 0.995
    proof = prove(problem, problem.robot, problem.envelopes, t, budget=10, gap=1e-3)
    return proof, json.loads(json.dumps(proof.file_dict()))


@pytest.mark.slow
def test_accepts_the_papers_proof(paper_proof):
    proof, data = paper_proof
    assert proof.status == "proved"
    check = check_proof(data, sample=30, workers=1)
    assert check.passed, check.failure
    (report,) = check.envelopes
    assert report["codac"] == report["leaves"] == proof.envelopes[0].boxes
    assert report["iv"] == 30


@pytest.mark.parametrize("seed", [4, 6, 9, 11])
@pytest.mark.slow
def test_accepts_proofs_of_random_arms(seed):
    """Skewed URDF axes, prismatic joints, both frames, spheres, cones, pyramids and
    triangles (arms of 2 to 6 joints): every leaf through Codac, and on arms of up to 4
    joints 5 leaves through mpmath's iv too (on a 6-joint arm iv takes some 6 s a leaf; the
    PUMA's proof, below, has its 6 joints checked through iv)."""
    robot, envelopes = random_robot(seed)
    t = np.random.default_rng(seed).uniform(0.2, 1.0, robot.dof) * 4e-4
    proof = prove(None, robot, envelopes, t, budget=0.2, gap=1e-2)
    data = json.loads(json.dumps(_file(proof, robot, t)))
    check = check_proof(data, sample=5 if robot.dof <= 4 else 0, workers=1)
    assert check.passed, check.failure


@pytest.mark.slow
def test_accepts_a_pivoted_and_periodic_proof():
    """The PUMA's cube (q1 pivoted about z, q6 over one turn) and its cone (q1, q6 held)."""
    problem = load_problem("puma560-cost")
    t = np.full(6, 3e-4)
    proof = prove(problem, problem.robot, problem.envelopes, t, budget=1, gap=5e-2)
    data = json.loads(json.dumps(proof.file_dict()))
    assert data["envelopes"][0]["reduction"]["pivot"] == {"joint": "q1", "axis": "z"}
    check = check_proof(data, sample=3)
    assert check.passed, check.failure


def _file(proof, robot, t):
    """A proof file for a robot without a Problem (the random arms)."""
    from toldesign.synthesis.prove import FORMAT, robot_dict

    names = robot.joint_names
    out = {"format": FORMAT, "robot": robot_dict(robot), "tolerances": dict(zip(
        names, t.tolist(), strict=True)), "envelopes": []}
    for e in proof.envelopes:
        entry = e.to_dict(names)
        entry.update(envelope=e.envelope.to_dict(), pieces=[p.to_dict() for p in e.pieces],
                     partition=e.partition.to_dict())
        out["envelopes"].append(entry)
    return out


@pytest.mark.slow
def test_a_lowered_leaf_is_refused(paper_proof):
    """The leaf that holds the worst configuration found has a true maximum of at least
    that lower bound: stored below it, the check fails on that leaf."""
    proof, data = paper_proof
    e = proof.envelopes[0]
    leaves = list(e.partition.leaves())
    q = e.configuration
    inside = [k for k, (lo, hi, _, _) in enumerate(leaves)
              if np.all(lo <= q) and np.all(q <= hi)]
    assert inside
    altered = copy.deepcopy(data)
    altered["envelopes"][0]["partition"]["bounds"][inside[0]] = e.lower * (1 - 1e-4)
    check = check_proof(altered, sample=0, workers=1)
    assert not check.passed
    assert check.failure["leaf"] == inside[0]
    assert check.failure["recomputed"] >= e.lower * (1 - 1e-9)


def test_a_dropped_leaf_is_refused(paper_proof):
    _, data = paper_proof
    altered = copy.deepcopy(data)
    partition = altered["envelopes"][0]["partition"]
    last = len(partition["splits"]) - 1
    assert partition["splits"][last] == -1  # pre-order ends on a leaf
    del partition["splits"][last], partition["bounds"][-1], partition["methods"][-1]
    check = check_proof(altered, sample=0, workers=1)
    assert not check.passed and "no leaf" in check.failure["why"]


def test_a_shrunk_root_and_a_false_claim_are_refused(paper_proof):
    _, data = paper_proof
    shrunk = copy.deepcopy(data)
    shrunk["envelopes"][0]["partition"]["roots"][0][4][1] -= 0.1  # q5 short of 180 deg
    assert "cover" in check_proof(shrunk, sample=0, workers=1).failure["why"]
    claim = copy.deepcopy(data)
    claim["envelopes"][0]["upper"] = 0.5
    assert "exceeds" in check_proof(claim, sample=0, workers=1).failure["why"]
    held = copy.deepcopy(data)  # q4 is no translation before the rotations: not holdable
    held["envelopes"][0]["reduction"]["held"].append("q4")
    roots = held["envelopes"][0]["partition"]["roots"][0]
    roots[3] = [roots[3][0], roots[3][0]]
    assert "no rule" in check_proof(held, sample=0, workers=1).failure["why"]


def test_partition_round_trip(paper_proof):
    proof, _ = paper_proof
    p = proof.envelopes[0].partition
    again = Partition.from_dict(json.loads(json.dumps(p.to_dict())))
    assert [leaf[2] for leaf in again.leaves()] == [leaf[2] for leaf in p.leaves()]
    assert [leaf[3] for leaf in again.leaves()] == [leaf[3] for leaf in p.leaves()]


@pytest.mark.slow
def test_checking_leaves_the_callers_floating_point_alone(paper_proof, tmp_path):
    """Importing Codac rounds the importing process upward and moves later results of other
    code in their last bits (a certification run after it found another worst
    configuration), so the checker loads Codac and mpmath's iv only in its workers: the
    caller's process, a fresh one here, has neither module after a check, and adds as it did."""
    import subprocess
    import sys

    _, data = paper_proof
    (tmp_path / "proof.json").write_text(json.dumps(data))
    script = ("import json, sys, numpy as np\n"
              "from toldesign.analysis.check_proof import check_proof\n"
              "assert check_proof(json.load(open(sys.argv[1])), sample=2, workers=1).passed\n"
              "print(sorted({'codac', 'mpmath'} & set(sys.modules)),"
              " bool(np.float64(1.0) + np.float64(1e-17) > 1.0))\n")
    out = subprocess.run([sys.executable, "-c", script, str(tmp_path / "proof.json")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["[]", "False"]


# --- the command lines ---------------------------------------------------------------------

@pytest.mark.slow
def test_prove_and_check_proof_on_the_command_line(tmp_path):
    runner = CliRunner()
    proof_file = tmp_path / "paper.json"
    result = runner.invoke(cli, ["prove", "benhabib1987", *PAPER, "--gap", "1e-3",
                                 "--budget", "20", "--proof", str(proof_file)])
    assert result.exit_code == 0, result.output
    assert "PROVED" in result.output
    checked = runner.invoke(cli, ["check-proof", str(proof_file), "--iv-leaves", "5"])
    assert checked.exit_code == 0, checked.output
    assert "CONFIRMED" in checked.output
    data = json.loads(proof_file.read_text())
    data["envelopes"][0]["partition"]["bounds"][0] = 0.0
    proof_file.write_text(json.dumps(data))
    refused = runner.invoke(cli, ["check-proof", str(proof_file), "--iv-leaves", "0"])
    assert refused.exit_code == 1 and "NOT CONFIRMED: envelope 0 leaf 0" in refused.output


def test_prove_json_and_exit_codes():
    runner = CliRunner()
    doubled = [a.replace("0.318081", "0.7").replace("3.18081", "7") for a in PAPER]
    result = runner.invoke(cli, ["prove", "benhabib1987", *doubled, "--budget", "5",
                                 "--json"])
    assert result.exit_code == 1
    data = json.loads(result.output)
    assert data["status"] == "disproved" and data["envelopes"][0]["lower"] > 1
    assert len(data["envelopes"][0]["worst_configuration"]) == 6
    close = [a.replace("0.318081", "0.3188").replace("3.18081", "3.188") for a in PAPER]
    result = runner.invoke(cli, ["prove", "benhabib1987", *close, "--budget", "0.3",
                                 "--gap", "1e-9"])
    assert result.exit_code == 1 and "OPEN" in result.output  # ~0.9999: not yet below 1


@pytest.mark.parametrize("semantics, why", [("paper", "linearised"),
                                            ("abs-bound", "linearised"),
                                            ("statistical", "not a worst case")])
def test_prove_refuses_the_linearised_and_statistical_semantics(semantics, why):
    result = CliRunner().invoke(cli, ["prove", "planar2r", "-t", "q1=1mrad",
                                      "--semantics", semantics])
    assert result.exit_code == 2 and why in result.output


def test_prove_refuses_a_task_space_workspace():
    result = CliRunner().invoke(cli, ["prove", "ur5e-drilling", "-t", "q1=1mrad"])
    assert result.exit_code == 2 and "task-space workspace" in result.output


def test_check_proof_refuses_what_is_not_a_proof(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    result = CliRunner().invoke(cli, ["check-proof", str(bad)])
    assert result.exit_code == 2 and "toldesign-proof/1" in result.output
    bad.write_text("not json")
    result = CliRunner().invoke(cli, ["check-proof", str(bad)])
    assert result.exit_code == 2 and "not JSON" in result.output
