import pytest

from .harness import Gcs


@pytest.fixture
def px4():
    gcs = Gcs(drones=2, autopilot="px4")
    yield gcs
    gcs.close()


@pytest.fixture
def ap():
    gcs = Gcs(drones=2, autopilot="ardupilot")
    yield gcs
    gcs.close()


@pytest.fixture(params=["px4", "ardupilot"])
def any_flavour(request):
    gcs = Gcs(drones=2, autopilot=request.param)
    yield gcs
    gcs.close()
