"""TOML text of a description (the standard library only reads TOML): plain keys first,
then sub-tables and arrays of tables (`[[segments]]`), so that files read top-down."""

from ..io import _toml_key, _toml_value


def _is_tables(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _table(lines: list, header: str, table: dict, array: bool = False, inline: bool = False):
    if header:
        lines.append("")
        lines.append(f"[[{header}]]" if array else f"[{header}]")
    nested = {}
    for key, value in table.items():
        if not inline and (isinstance(value, dict) or _is_tables(value)):
            nested[key] = value
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in nested.items():
        sub = f"{header}.{_toml_key(key)}" if header else _toml_key(key)
        if isinstance(value, dict):
            # `[advanced]` holds module-tree values: one inline table per path.
            _table(lines, sub, value, inline=key == "advanced" and not header)
        else:
            for item in value:
                _table(lines, sub, item, array=True)


def to_toml(doc: dict) -> str:
    lines: list[str] = []
    _table(lines, "", doc)
    return "\n".join(lines).lstrip("\n") + "\n"
