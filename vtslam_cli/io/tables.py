"""Column edits on Arrow tables that keep each column's type, shared by the frames and segments tables."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pyarrow as pa

__all__ = ["replace_columns"]


def replace_columns(table: pa.Table, columns: Mapping[str, Any]) -> pa.Table:
    """``table`` with each named column replaced by ``values``, cast to the column's own type."""
    for name, values in columns.items():
        field = table.schema.field(name)
        table = table.set_column(table.schema.get_field_index(name), name, pa.array(values, field.type))
    return table
