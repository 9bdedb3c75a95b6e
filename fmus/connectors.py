"""Acausal connectors: what of rumoca's connection semantics the back end accepts.

rumoca 0.10 expands ``connect()`` itself: its flat IR holds one equation per pair of
potential variables of a connection set (origin ``Connection``) and one sum-to-zero per set
of flow variables (origin ``FlowSum``, signs as the Modelica specification's section 9.2
gives them: + for inside connectors, - for outside ones), and sets the flow variable of
an unconnected connector to zero (section 9.2, "Unconnected connectors"; a public
connector of the top-level model counts as connected to nothing, so its flows are zero
as well). Those are equations like any other, so a ``flow`` variable is an ordinary
unknown here. What the back end does not take on:

- ``stream`` variables (``inStream``/``actualStream`` need the mixing rules of section
  15, which rumoca does not expand);
- overconstrained connectors (``Connections.root``/``branch``/``potentialRoot``,
  MultiBody's frames: the virtual connection graph of section 9.4 needs the
  equalityConstraint equations of a spanning tree).

Both are refused with the file and line of the declaration.
"""
from __future__ import annotations

__all__ = ["connector_refusal", "CONNECTION_ORIGINS", "equation_origin"]

# the origins of the equations rumoca generates from connect() (flat IR "origin" tags)
CONNECTION_ORIGINS = frozenset({"Connection", "FlowSum", "UnconnectedFlow"})


def connector_refusal(name: str, body: dict) -> str | None:
    """Why the flat IR variable ``name`` cannot be built, or None when it can.

    Parameters
    ----------
    name : str
        Flattened name (``r.p.i``).
    body : dict
        Its entry of ``to_dict("flat")["variables"]``.
    """
    if body.get("stream"):
        return (f"stream variables are not supported ({name}: stream connectors need inStream/actualStream "
                f"and the mixing rules of the Modelica specification, section 15)")
    if body.get("is_overconstrained") or body.get("oc_record_path"):
        return (f"overconstrained connectors are not supported ({name}: Connections.root/branch and "
                f"equalityConstraint, the virtual connection graph of section 9.4)")
    return None


def equation_origin(entry: dict) -> str:
    """A short description of where rumoca says an equation comes from (for messages).

    >>> equation_origin({"origin": {"FlowSum": {"description": "a.i + b.i = 0"}}})
    'flow sum a.i + b.i = 0 (from connect)'
    >>> equation_origin({"origin": {"Connection": {"lhs": "a.v", "rhs": "b.v"}}})
    'connection a.v = b.v'
    >>> equation_origin({"origin": {"ComponentEquation": {"component": "r"}}})
    ''
    """
    origin = entry.get("origin")
    if not isinstance(origin, dict) or len(origin) != 1:
        return ""
    (kind, body), = origin.items()
    body = body if isinstance(body, dict) else {}
    if kind == "FlowSum":
        return f"flow sum {body.get('description', '')} (from connect)".replace("  ", " ")
    if kind == "Connection":
        return f"connection {body.get('lhs', '?')} = {body.get('rhs', '?')}"
    return ""
