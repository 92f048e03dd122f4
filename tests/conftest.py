import matplotlib
import pytest

matplotlib.use("Agg")

from armctl import ArmParameters  # noqa: E402


@pytest.fixture
def p_thesis():
    """Table 5.2 of the thesis with the list-of-symbols constants."""
    return ArmParameters.thesis()
