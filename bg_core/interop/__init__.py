"""Bridges to other tools; each module imports its tool lazily, inside its functions.

- :mod:`bg_core.interop.fdt`: export of the diagnostic relations to the Fault Diagnosis
  Toolbox (PyPI ``faultdiagnosistoolbox``) and its structural detectability and
  isolability analyses, used to cross-check the ARRs and fault signature matrices.
"""

__all__: list[str] = []
