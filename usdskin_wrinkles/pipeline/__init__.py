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

from usdskin_wrinkles.core.lazy import exports_table, lazy_exports

#: where each public name is defined: ``submodule: Name Name ...``
_EXPORTS = exports_table("""
    process: process_stage ProcessSummary
    options: ProcessOptions
    simulate: simulate_stage SimulationSummary
    discover: discover_stage DiscoverSummary
    frames: parse_frame_list
""")

__all__ = ["process_stage", "ProcessOptions", "ProcessSummary", "simulate_stage",
           "SimulationSummary", "discover_stage", "DiscoverSummary", "parse_frame_list"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
