"""ForcePlanner backends: a registry of names, one module per solver.

``ForcePlanner(grasp, backend=name)`` builds its backend through :func:`make_backend`,
which looks ``name`` up here.  Built in:

* ``"native"``: graspopt's own interior-point method on the cone program
  (:mod:`graspopt.solvers.native`);
* ``"clarabel"``: the same cone program, Clarabel called directly
  (:mod:`graspopt.solvers.clarabel_conic`);
* ``"qp"`` (= ``"qp:osqp"``), ``"qp:daqp"``, ``"qp:proxqp"``: the QP of
  :mod:`graspopt.solvers.qp` on a persistent solver (``qp_osqp``, ``qp_daqp``, ``qp_proxqp``);
* ``"qp:<solver>"``: the same QP through qpsolvers, any installed solver (``qp_qpsolvers``).

A new backend is a :class:`graspopt.solvers.base.Backend` subclass and one
:func:`register_backend` call; its factory receives the layout, the objective and
the planner's options (``n_torque``, ``tie_break``, ``Gs``, ``facets``,
``solver_options``, ``regularization`` when given) and takes what it uses.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from graspopt.layout import Layout
from graspopt.solvers.base import Backend, BackendResult
from graspopt.status import ACCEPTED

if TYPE_CHECKING:
    from graspopt.solvers.qp import QPBackend

__all__ = ["ACCEPTED", "BACKENDS", "Backend", "BackendFactory", "BackendResult", "Layout", "available_backends",
           "make_backend", "register_backend"]

#: ``factory(layout, objective, **options) -> Backend``
BackendFactory = Callable[..., Backend]

_REGISTRY: dict[str, BackendFactory] = {}
#: family prefix ("qp:") -> factory called with solver=<the rest of the name>
_FAMILIES: dict[str, BackendFactory] = {}


def register_backend(name: str, factory: BackendFactory) -> None:
    """Make ``ForcePlanner(backend=name)`` build ``factory(layout, objective, **options)``.

    A name ending in ``":<solver>"`` (``"qp:<solver>"``) registers a family: every name
    with that prefix and no backend of its own gets ``factory(..., solver=<the rest>)``.
    Registering a name again replaces its factory.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name={name!r}: must be a non-empty string")
    if not callable(factory):
        raise ValueError(f"factory={factory!r}: must be callable (layout, objective, **options) -> Backend")
    if name.endswith(":<solver>"):
        _FAMILIES[name.removesuffix("<solver>")] = factory
    else:
        _REGISTRY[name] = factory


def available_backends() -> tuple[str, ...]:
    """The backend names ForcePlanner accepts, a family as ``"<prefix>:<solver>"``."""
    return (*_REGISTRY, *(f"{prefix}<solver>" for prefix in _FAMILIES))


def make_backend(spec: str, layout: Layout, objective: str, **options: Any) -> Backend:
    """Build the backend named ``spec``; ValueError for an unknown or unavailable one."""
    if isinstance(spec, str):
        if spec in _REGISTRY:
            return _REGISTRY[spec](layout, objective, **options)
        for prefix, factory in _FAMILIES.items():
            if spec.startswith(prefix) and len(spec) > len(prefix):
                return factory(layout, objective, solver=spec[len(prefix):], **options)
    raise ValueError(f"backend={spec!r}: must be one of {available_backends()}")


# -- the built-in backends: each solver's module is imported when it is first used -------------
def _refuse_qp_options(backend: str, options: dict[str, Any]) -> None:
    """ValueError when a QP-only option is given to a cone backend (it would be ignored silently)."""
    from graspopt.solvers.qp import DEFAULT_FACETS

    given = [name for name, unset in (("solver_options", None), ("regularization", None), ("facets", DEFAULT_FACETS))
             if options.get(name, unset) != unset]
    if given:
        raise ValueError(f"{', '.join(given)}: taken by the QP backends only (backend={backend!r} solves the cone "
                         "program with its own fixed settings: docs/decisions.md)")


def _native(layout: Layout, objective: str, **options: Any) -> Backend:
    from graspopt.solvers.native import NativeBackend

    _refuse_qp_options("native", options)
    return NativeBackend(layout, objective, n_torque=options.get("n_torque", 0),
                         tie_break=options.get("tie_break", True), Gs=options.get("Gs"),
                         warm_start=options.get("warm_start", True))


def _clarabel(layout: Layout, objective: str, **options: Any) -> Backend:
    from graspopt.solvers.clarabel_conic import ClarabelBackend

    _refuse_qp_options("clarabel", options)
    return ClarabelBackend(layout, objective, n_torque=options.get("n_torque", 0),
                           tie_break=options.get("tie_break", True), Gs=options.get("Gs"))


def _qp(adapter: Callable[[], type[QPBackend]], solver: str | None = None) -> BackendFactory:
    """A factory of the QP adapter class ``adapter()`` returns (imported on first use)."""

    def factory(layout: Layout, objective: str, **options: Any) -> Backend:
        from graspopt.solvers.qp import DEFAULT_FACETS

        name = options.get("solver", solver)
        return adapter()(layout, objective, solver=str(name), n_torque=options.get("n_torque", 0),
                         facets=options.get("facets", DEFAULT_FACETS), regularization=options.get("regularization"),
                         solver_options=options.get("solver_options"), Gs=options.get("Gs"))

    return factory


def _osqp() -> type[QPBackend]:
    from graspopt.solvers.qp_osqp import OSQPBackend

    return OSQPBackend


def _daqp() -> type[QPBackend]:
    from graspopt.solvers.qp_daqp import DAQPBackend

    return DAQPBackend


def _proxqp() -> type[QPBackend]:
    from graspopt.solvers.qp_proxqp import ProxQPBackend

    return ProxQPBackend


def _qpsolvers() -> type[QPBackend]:
    from graspopt.solvers.qp_qpsolvers import QpsolversBackend

    return QpsolversBackend


register_backend("native", _native)
register_backend("clarabel", _clarabel)
register_backend("qp", _qp(_osqp, "osqp"))
register_backend("qp:osqp", _qp(_osqp, "osqp"))
register_backend("qp:daqp", _qp(_daqp, "daqp"))
register_backend("qp:proxqp", _qp(_proxqp, "proxqp"))
register_backend("qp:<solver>", _qp(_qpsolvers))

#: The built-in backend names (:func:`available_backends` also lists those registered later).
BACKENDS = available_backends()
