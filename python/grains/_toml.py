"""A dict as TOML text, for grains.Study.from_dict: the study file's key
table then reads it (docs/config.md), with its defaults, ranges and messages.

{"contact": {"mu": 0.3}, "stage": [{"kind": "src", "gamma": 1e-3}]} becomes
[contact] mu = 0.3 and one [[stage]] table; a list of tables is an array of
tables, any other list an array.
"""
import math


def _key(k):
    if not isinstance(k, str):
        raise ValueError(f"study key {k!r}: must be a string")
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return _string(k)


def _string(s):
    out = ['"']
    for c in s:
        if c == '"':
            out.append('\\"')
        elif c == "\\":
            out.append("\\\\")
        elif c == "\n":
            out.append("\\n")
        elif c == "\t":
            out.append("\\t")
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    out.append('"')
    return "".join(out)


def _value(v, where):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return _string(v)
    if hasattr(v, "__fspath__"):
        return _string(str(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x, where) for x in v) + "]"
    if hasattr(v, "item"):  # numpy scalars
        return _value(v.item(), where)
    raise ValueError(f"{where} = {v!r}: must be a number, a string, a boolean or a list of them")


def _is_table_list(v):
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def dumps(d):
    """TOML text of a two-level dict: {section: {key: value}} and
    {section: [{key: value}, ...]} (arrays of tables, as [[stage]])."""
    if not isinstance(d, dict):
        raise ValueError(f"study: must be a dict of sections (got {type(d).__name__})")
    lines = []
    for section, body in d.items():
        name = _key(section)
        if isinstance(body, dict):
            lines.append(f"[{name}]")
            for k, v in body.items():
                if isinstance(v, dict):
                    raise ValueError(f"{section}.{k}: a table inside [{section}] is not a study key")
                lines.append(f"{_key(k)} = {_value(v, f'{section}.{k}')}")
            lines.append("")
        elif _is_table_list(body):
            for t, table in enumerate(body, 1):
                lines.append(f"[[{name}]]")
                for k, v in table.items():
                    lines.append(f"{_key(k)} = {_value(v, f'{section}.{t}.{k}')}")
                lines.append("")
        else:
            raise ValueError(f"study section {section!r}: must be a dict of keys (or, for stage, a list "
                             f"of dicts); got {type(body).__name__}")
    return "\n".join(lines)
