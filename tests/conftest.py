import os

# Two workers on two cores: a BLAS that also starts a thread per core only oversubscribes them
# (the suite's matrices are small). Set before numpy loads; a value the caller set is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# before numpy: ykgen asks numpy for its AVX-512-free kernels (ykgen/__init__.py), so that the
# figures the tests compare with the pages are the same bits on every x86-64 machine
import ykgen  # noqa: E402,F401

import fcntl  # noqa: E402
import importlib.util  # noqa: E402
import pickle  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ykgen.design import assembly as D  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _build_cache(tmp_path_factory):
    """One folder of compiled regulators for the whole session (ykgen.codegen.verify,
    BUILD_CACHE_VARIABLE): the workers and the commands they start compile each source once."""
    root = tmp_path_factory.getbasetemp()
    if root.name.startswith("popen-gw"):
        root = root.parent
    from ykgen.codegen.verify import BUILD_CACHE_VARIABLE
    os.environ.setdefault(BUILD_CACHE_VARIABLE, str(root / "compiled"))


@pytest.fixture(scope="session")
def strut():
    return D.load_design("strut")


@pytest.fixture(scope="session")
def gipsa():
    return D.load_design("gipsa")


def _figures_module():
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "figures.py"
    spec = importlib.util.spec_from_file_location("figures", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


FIGURES = _figures_module()


@pytest.fixture(scope="session")
def figure_source(tmp_path_factory):
    """figure_source(name) -> (printed text, JSON document) of one source of
    benchmarks/figures.py, run once for the whole session: the pytest-xdist workers share one
    result through a locked file, so the docs' figures and the tests that assert on the same
    run cost one run."""
    root = tmp_path_factory.getbasetemp()
    if root.name.startswith("popen-gw"):
        root = root.parent
    folder = root / "figure-sources"
    folder.mkdir(exist_ok=True)

    def get(name):
        path = folder / f"{name}.pickle"
        with open(folder / f"{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if path.exists():
                return pickle.loads(path.read_bytes())
            result = FIGURES.SOURCES[name]()
            path.write_bytes(pickle.dumps(result))
            return result
    return get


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
              "test_misra_rules_reported", "test_quoted_figures", "test_random_plants_in_bad",
              "test_strut_from_its_chirp_experiment", "test_the_map_against", "test_robustness_plot",
              "test_the_emitted_excitation", "test_engine_c_gives", "test_acceptance_on_the_coupled",
              "test_a_coupling_that_breaks", "test_without_coupling_each_channel", "test_platform_unit_bit_exact",
              "test_rtl_cycles", "test_platform_unit_compiles", "test_cli_platform_commands",
              "test_the_report_and_its_formats", "test_analytic_bounds_hold",
              # q31: what needs the strut's plan (its range runs) or long runs of the integer reference
              "test_bit_exact_host_strut", "test_bit_exact_every_basis", "test_formats_hold_runs",
              "test_q31_generate_and_verify", "test_a_random_plant_in_q31", "test_no_undefined_behaviour",
              "test_saturates_and_counts", "test_formats_follow_the_design", "test_rtl_runs_the_q31",
              "test_bit_exact_fault_scenarios", "test_gipsa_on_a_core", "test_tones_a_decade_apart")


def pytest_collection_modifyitems(config, items):
    for item in items:
        mod = item.module.__name__.rsplit(".", 1)[-1]
        quick_figures = item.name.startswith("test_quoted_figures") and ("[modes-" in item.name or "[design-" in item.name)
        if mod in SLOW_MODULES or (item.name.startswith(SLOW_TESTS) and not quick_figures):
            item.add_marker(pytest.mark.slow)
