"""Variable table of the generic CSV-table FMU (cosim.table_fmu): one binary for every table.

The columns are dynamic outputs (hook ``dynamic_outputs``: value references after this table),
named per table by the model description that ``write_table_fmu`` generates; the instantiation
token of each archive is in its ``resources/instantiationToken.txt`` (``TOKEN = "resources"``).
"""

from cosim.fmubuild import Integer

IDENTIFIER = "cosim_table"
DESCRIPTION = "table"
SOURCES = ["table.c"]
HOOKS = ("instantiate", "dynamic_outputs")
TOKEN = "resources"
# no INTERNAL_STEP: one evaluation per communication step, at its end; any step is taken

VARIABLES = [
    Integer("interpolation", "parameter", start=0, min=0, max=1,
            description="0: linear between rows, 1: hold the last row with time <= t",
            source="derived: the interpolation of the [[inputs]] entry the table comes from"),
]
