"""Design of the complete two-stage controller for an identified link (docs/design.md)."""

from flexlink.design.design import DesignReport, ModeDamping, design_controller
from flexlink.design.spec import DesignError, DesignSpec

__all__ = ["DesignError", "DesignReport", "DesignSpec", "ModeDamping", "design_controller"]
