"""The pipeline layer: the subcommands' work as Python functions (orchestration over
``usd/`` and ``core/``).

Public API (each subcommand is a function with the CLI's parameters):

- :func:`process_stage` (``usdskin-wrinkles process``) with :class:`ProcessOptions`
  (every option declared once) and its result :class:`ProcessSummary`;
- :func:`simulate_stage` (``simulate``) and :class:`SimulationSummary`;
- :func:`discover_stage` (``discover``) and :class:`DiscoverSummary`;
- :func:`parse_frame_list`: a farm frame list (``--frames``) as times.

The wing behind :func:`process_stage` (``run_guard``, ``options``, ``backends/``,
``strain_pass``, ``plan``, ``compose``, ``bake``, ``records``...) is implementation:
import from those modules only to extend them (docs/architecture.md says where).
The names are imported lazily, so importing this package loads neither pxr nor numpy.
"""

from __future__ import annotations

from usdskin_wrinkles.core.lazy import lazy_exports

#: public name -> the module that defines it
_EXPORTS = {
    "process_stage": "process",
    "ProcessOptions": "options",
    "ProcessSummary": "process",
    "simulate_stage": "simulate",
    "SimulationSummary": "simulate",
    "discover_stage": "discover",
    "DiscoverSummary": "discover",
    "parse_frame_list": "frames",
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
