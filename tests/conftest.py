import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING


def pytest_addoption(parser):
    parser.addoption("--device", default="cpu", help="Warp device for the tests (default cpu)")


@pytest.fixture(scope="session")
def device(request):
    wp.init()
    return wp.get_device(request.config.getoption("--device"))
