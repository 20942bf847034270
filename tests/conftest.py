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


# The edit-test loop: `pytest -m "not slow"` leaves out what compiles for targets, emulates,
# writes reports or runs whole scenarios (CI runs everything).
SLOW_MODULES = {"test_size", "test_pil", "test_report", "test_spec", "test_soak", "test_matrix", "test_faults"}
SLOW_TESTS = ("test_bit_exact_full_scenarios", "test_bit_exact_random_plants", "test_bit_exact_without_the_prior",
              "test_address_and_undefined", "test_cppcheck_clean", "test_strict_warnings", "test_relative_paths",
              "test_stale_copy", "test_against_an_unchanged", "test_one_ulp_change", "test_float32_and_float64_agree",
              "test_noise_prior_is_the_least", "test_sigterm_during_report", "test_verify_leaves_nothing",
              "test_json_never_overwrites", "test_each_check_catches", "test_the_largest_accepted_limits",
              "test_scenario_fault_and_model_numbers", "test_every_numeric_key_at_its_extremes",
              "test_report_keeps_a_file", "test_related_names_and_every_c_header",
              "test_misra_rules_reported")


def pytest_collection_modifyitems(config, items):
    for item in items:
        mod = item.module.__name__.rsplit(".", 1)[-1]
        if mod in SLOW_MODULES or item.name.startswith(SLOW_TESTS):
            item.add_marker(pytest.mark.slow)
