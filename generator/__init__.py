"""ykgen: adaptive Youla-parameterized vibration regulators, from a plant model to proven C.

The design math lives in small modules, each a set of pure functions on plain data:
``plant`` (models), ``central`` (LQG), ``youla`` (T blocks, Q basis, theta*),
``realization`` (modal / dense), ``rls`` (U-D RLS), ``reference`` (the exact step),
``simulate`` (scenarios and metrics), ``design`` (assembly from a design file).
"""

__version__ = "0.1.0"

from .errors import YkgenError  # noqa: F401
