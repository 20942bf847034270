"""Design: the plant models, the central LQG controller, the Youla blocks, the U-D RLS and the
assembly of a design file into a Design. The public entry points are here:
``load_design(spec)`` and ``from_model(secondary, primary)`` give a Design,
``coefficients(design)`` the coefficient set the reference and the C share."""
from .assembly import EXAMPLES, Design, build, coefficients, example_text, from_model, load_design  # noqa: F401
