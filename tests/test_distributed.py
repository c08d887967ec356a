"""One streamed workspace spread over a 2-worker Dask LocalCluster (processes): the same
answer as the single-process run, to 1e-9 (the issue's bound; rays take the exact root, so
they agree to round-off; optima are solved on the same candidates in the same order).

Each worker draws its part's chunks from the seed and the chunk index (`Sampler.parts`);
the parts together are every chunk once (checked here against the whole sampler)."""

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")  # the studies extra, in the test extra

from toldesign import load_problem  # noqa: E402
from toldesign.app.distributed import on_cluster  # noqa: E402

SAMPLES = 250_000  # above workspace.IN_MEMORY: streamed


@pytest.fixture(scope="module")
def address():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_the_parts_are_every_chunk_once():
    """A streamed pass over each part (`each_chunk`, as a worker runs it) sees its chunks,
    and the parts together see every configuration of the whole exactly once."""
    from toldesign.analysis.streaming import each_chunk

    sampler = load_problem("benhabib1987").with_samples(SAMPLES).sampler
    seen = [(start, Q) for part in sampler.parts(3)
            for start, Q in each_chunk(part, lambda start, Q: (start, Q.copy()))]
    seen.sort(key=lambda item: item[0])
    assert [start for start, _ in seen] == list(sampler.starts())
    np.testing.assert_array_equal(np.vstack([Q for _, Q in seen]), sampler.sample())


@pytest.mark.parametrize("name, semantics", [("benhabib1987-fig10", None),
                                             ("puma560-cost", None),
                                             ("stanford", "statistical")])
@pytest.mark.slow
def test_a_spread_solve_is_the_single_process_one(address, name, semantics):
    problem = load_problem(name).with_samples(SAMPLES)
    assert problem.streamed
    alone = problem.solve(semantics).results
    passes = []
    with on_cluster(address, name, SAMPLES) as spread:
        def counted(pass_name, arguments):
            passes.append(pass_name)
            return spread(pass_name, arguments)

        spread_out = problem.solve(semantics, spread=counted).results
    assert passes  # the cluster ran them, not this process
    for a, b in zip(spread_out, alone, strict=True):
        np.testing.assert_allclose(a.tolerances, b.tolerances, rtol=1e-9, atol=0)


@pytest.mark.slow
def test_a_bad_scheduler_is_named():
    from toldesign.errors import InputError

    with pytest.raises(InputError) as caught, on_cluster("tcp://127.0.0.1:9", "planar2r",
                                                         None):
        pass
    assert caught.value.field == "scheduler"


@pytest.mark.slow
def test_solve_on_a_scheduler_through_the_cli(address):
    import json

    from click.testing import CliRunner

    from toldesign.app.cli import cli

    args = ["solve", "benhabib1987-fig10", "--samples", str(SAMPLES), "--json"]
    here = CliRunner().invoke(cli, args)
    there = CliRunner().invoke(cli, args + ["--scheduler", address])
    assert here.exit_code == there.exit_code == 0, there.output
    for a, b in zip(json.loads(there.stdout)["results"], json.loads(here.stdout)["results"],
                    strict=True):
        for joint, value in b["tolerances"].items():
            assert a["tolerances"][joint] == pytest.approx(value, rel=1e-9, abs=0)
    refused = CliRunner().invoke(cli, args + ["--scheduler", "tcp://127.0.0.1:9"])
    assert refused.exit_code == 2 and "--scheduler" in refused.stderr
    small = CliRunner().invoke(cli, ["solve", "planar2r", "--scheduler", "tcp://127.0.0.1:9"])
    assert small.exit_code == 0 and "solved here" in small.stderr  # held in memory: no cluster


def test_a_study_runs_on_an_existing_cluster(address, tmp_path):
    """`toldesign study --scheduler ADDRESS`: the points on the cluster's workers, each the
    in-process solve (1e-9), and the cluster left running for its owner."""
    from toldesign.app.study import run_study
    from toldesign.model.study import load_study

    path = tmp_path / "study.toml"
    path.write_text('problem = "planar2r"\n[[axes]]\npath = "envelopes[0].radius"\n'
                    'values = ["0.5 mm", "1 mm", "2 mm"]\n')
    study = load_study(path)
    run = run_study(study, tmp_path / "out", scheduler=address, figures=False)
    assert run.computed == 3 and run.failed == 0
    import json

    from toldesign.model.loader import problem_from_dict

    rows = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    for point, row in zip(study.points, rows, strict=True):
        alone = problem_from_dict(point.problem).solve().results[0].tolerances
        assert row["status"] == "ok"
        np.testing.assert_allclose([row["t.q1"], row["t.q2"]], alone, rtol=1e-9, atol=0)
    with distributed.Client(address, timeout="10s") as client:  # still up
        assert len(client.scheduler_info()["workers"]) == 2


@pytest.mark.parametrize("name", ["puma560-cost", "benhabib1987-fig10"])
@pytest.mark.slow
def test_more_parts_than_chunks_leave_some_empty_and_change_nothing(name):
    """250,000 samples are 3 chunks: 5 parts leave two empty, which every pass must take
    (the spread run here in process, part by part, as workers would)."""
    from toldesign.synthesis import scale

    problem = load_problem(name).with_samples(SAMPLES)
    setup = problem.allocation
    parts = problem.sampler.parts(5)
    assert [len(p.starts()) for p in parts] == [1, 1, 1, 0, 0]

    def spread(pass_name, arguments):
        semantics, *rest = arguments
        return [scale.run_part(pass_name, problem.robot, part, problem.envelopes,
                               setup.groups, semantics, setup.fixed, tuple(rest))
                for part in parts]

    for a, b in zip(problem.solve(spread=spread).results, problem.solve().results,
                    strict=True):
        np.testing.assert_allclose(a.tolerances, b.tolerances, rtol=1e-9, atol=0)


def _parts_run(client) -> int:
    """How many `run_part` tasks the scheduler has seen finish (its task prefixes' counts)."""
    def probe(dask_scheduler):
        prefix = dask_scheduler.task_prefixes.get("run_part")
        return 0 if prefix is None else int(prefix.state_counts.get("memory", 0))

    return client.run_on_scheduler(probe)


@pytest.mark.slow
def test_a_studys_streamed_points_spread_their_passes(address, tmp_path):
    """A study of streamed workspaces (250,000 samples a point): each point is solved on the
    client with its passes on every worker (a ray's one pass: a run_part task per worker),
    and
    gives the single-process answer to 1e-9."""
    import json
    import os

    from toldesign.app.study import run_study
    from toldesign.model.loader import problem_from_dict
    from toldesign.model.study import load_study

    path = tmp_path / "study.toml"
    path.write_text(f'problem = "benhabib1987-fig10"\n[set]\n"workspace.samples" = {SAMPLES}\n'
                    '[[axes]]\npath = "robot.tool.xyz[2]"\nvalues = ["0.1 m", "0.2 m"]\n')
    study = load_study(path)
    with distributed.Client(address, timeout="10s") as client:
        before = _parts_run(client)
        run = run_study(study, tmp_path / "out", scheduler=address, figures=False)
        spread = _parts_run(client) - before
    assert run.computed == 2 and run.failed == 0
    assert spread >= 2 * 2 and spread % 2 == 0  # two points, each pass on both workers
    assert all(r["worker"].endswith(f":{os.getpid()}") for r in run.records)  # the client
    rows = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    for point in study.points:
        alone = problem_from_dict(point.problem).solve().to_dict()["results"]
        mine = [r for r in rows if r["point"] == point.index]
        assert len(mine) == len(alone)
        for row, result in zip(mine, alone, strict=True):
            expected = result["tolerances"]
            got = {j: row[f"t.{j}"] for j in expected}
            assert got == pytest.approx(expected, rel=1e-9, abs=0)


@pytest.mark.slow
def test_a_streamed_cell_spread_is_the_single_process_one(address):
    """The drilling cell at 13,000 poses (streamed: x 16 possible branches): each worker
    draws its part's pose chunks and solves their inverse kinematics itself."""
    problem = load_problem("ur5e-drilling").with_samples(13_000)
    assert problem.streamed
    alone = problem.solve().results
    passes = []
    with on_cluster(address, "ur5e-drilling", 13_000) as spread:
        def counted(pass_name, arguments):
            passes.append(pass_name)
            return spread(pass_name, arguments)

        spread_out = problem.solve(spread=counted).results
    assert passes == ["rays"]
    np.testing.assert_allclose(spread_out[0].tolerances, alone[0].tolerances, rtol=1e-9, atol=0)
