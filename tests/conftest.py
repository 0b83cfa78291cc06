import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING


def pytest_addoption(parser):
    parser.addoption("--device", default="cpu", help="Warp device for the tests (default cpu)")


@pytest.fixture(scope="session")
def device(request):
    wp.init()
    return wp.get_device(request.config.getoption("--device"))


TINY_DX = 3.0e-3
"""The meal tests' spacing (test_meal.DX): the beads are 4 particles across; enough for the pipeline, not for the
physics."""


@pytest.fixture(scope="session")
def eb_scene():
    """The EB baseline (paper_scene eb_ts0025) at dx = 3 mm."""
    from warpgut.stomach.author import paper_scene

    return paper_scene("eb_ts0025", dx=TINY_DX)


TINY_RUN = {"device": "cpu", "output_interval": 0.002, "settle": False, "progress": False, "density_tolerance": 0.2}
"""The run_meal settings of tiny_runs (with end_time 0.006 s: 4 outputs, 31 steps). Started from the lattice as
built, without the settle: since the fill keeps out of every wall node's penalty reach (3c88ac4) the unsettled
liquid closes that gap at once, and a few of its particles reach 1.11-1.12 rho0 at 4.2 ms, over the run's default
bound of 0.1 (a pipeline test, not a physics one)."""


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory, eb_scene):
    """The EB baseline at dx = 3 mm without settling: 3 outputs 2 ms apart uninterrupted, and the same run
    stopped after the first output and resumed. Read them, never write into their folders (copy them)."""
    from warpgut.stomach.run import run_meal

    root = tmp_path_factory.mktemp("runs")
    kw = {**TINY_RUN, "log": lambda *a: None}
    lines = []
    full = run_meal(eb_scene, out=str(root / "full"), end_time=0.006, **{**kw, "log": lines.append})
    full["log"] = lines
    cut = run_meal(eb_scene, out=str(root / "cut"), end_time=0.002, **kw)
    resumed = run_meal(eb_scene, out=str(root / "cut"), end_time=0.006, resume=True, **kw)
    resumed["first_call"] = cut  # the summary of the call the resume went on from
    return full, resumed
