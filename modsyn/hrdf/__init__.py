"""HRDF, the HEBI Robot Description Format (HebiRobotics/hebi-hrdf, FORMAT.md v1.6.0): export and import.

Export (`export_hrdf`) writes an arrangement of HEBI X-series modules as an HRDF chain; import (`import_hrdf`) reads
the actuator, link, bracket and end-effector elements of one or more HRDF files (a user's kit) into a catalogue, with
each file's robot as an arrangement of it. Elements HRDF defines but modsyn cannot model as HEBI X-series parts
(rigid-body, joint, R-/T-series types, inline links, trees) are refused with the file and element named.

The rooms: `formula` (HRDF's value types), `read` (XML, includes, the element vocabulary), `mapping` (elements as
modules), `importer` (the catalogue), `export`.
"""
from __future__ import annotations

from .export import WRITE_VERSION, export_hrdf, hebi_element
from .formula import parse_formula, parse_rotation, parse_translation
from .importer import HrdfImport, import_hrdf, module_set_from_hrdf
from .mapping import X5_PARALLEL, bracket_name, element_module, link_name, same_data, x5_parallel
from .read import (ACTUATOR_TYPES, ATTRIBUTES, BRACKET_TYPES, END_EFFECTOR_TYPES, LINK_TYPES, OVERRIDES, VERSIONS,
                   HrdfElement, HrdfRobot, check_interfaces, read_hrdf)

__all__ = ["ACTUATOR_TYPES", "ATTRIBUTES", "BRACKET_TYPES", "END_EFFECTOR_TYPES", "LINK_TYPES", "OVERRIDES",
           "VERSIONS", "WRITE_VERSION", "X5_PARALLEL", "HrdfElement", "HrdfImport", "HrdfRobot", "bracket_name",
           "check_interfaces", "element_module", "export_hrdf", "hebi_element", "import_hrdf", "link_name",
           "module_set_from_hrdf", "parse_formula", "parse_rotation", "parse_translation", "read_hrdf", "same_data",
           "x5_parallel"]
