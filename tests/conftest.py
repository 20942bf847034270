import numpy as np
import pytest

from ykgen import design as D


@pytest.fixture(scope="session")
def strut():
    return D.load_design("strut")


@pytest.fixture(scope="session")
def gipsa():
    return D.load_design("gipsa")


def bits(a):
    a = np.asarray(a)
    return a.view(np.uint32 if a.dtype == np.float32 else np.uint64)
