"""pydantic models of texgraph/1 generated from the node registry, and the JSON Schema.

One model per node type (``type`` literal, typed ``params`` with ranges and docs, typed
``inputs`` that accept a link string or a literal), combined in a union discriminated by
``type``. A ``stack`` param's entries get a model from its declared ``entry`` fields; a
``file`` param is a string marked ``"x-texgraph-kind": "file"``. ``texgraph schema`` and
``GET /api/schema`` print ``graph_json_schema()``.
Semantic checks the schema cannot express (links resolve, no cycles, socket conversions) are
done by texgraph.core.graph.validate, which gives the error messages users see.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, create_model

from texgraph import nodes as _nodes  # noqa: F401
from texgraph.core.channels import CHANNELS
from texgraph.core.graph import ID_PATTERN
from texgraph.core.spec import REGISTRY, InputSpec, ParamSpec
from texgraph.core.values import SEED_MAX

Number = Annotated[float, Field(allow_inf_nan=False)]
Triple = tuple[Number, Number, Number]
LinkStr = Annotated[str, Field(pattern=r"^[^.\s]+(\.[A-Za-z0-9_]+)?$",
                               description="link: 'id' or 'id.output'")]


def _input_type(socket: str) -> Any:
    """A link or a literal of the socket (a number broadcasts to colour / vector)."""
    return (LinkStr | Number) if socket == "float" else (LinkStr | Triple | Number)


def _entry_model(owner: str, p: ParamSpec) -> type[BaseModel]:
    """The model of one entry of a stack param, from its declared ``entry`` fields (an
    input field with default None is required)."""
    fields: dict[str, Any] = {}
    for f in p.entry:
        if isinstance(f, InputSpec):
            fields[f.name] = (_input_type(f.socket),
                              Field(... if f.default is None else f.default, description=f.doc))
        else:
            fields[f.name] = (_param_type(owner, f), Field(f.default, description=f.doc))
    name = "".join(w.capitalize() for w in f"{owner}_{p.name}_entry".split("_"))
    return create_model(name, __config__=ConfigDict(extra="forbid"), **fields)


def _param_type(owner: str, p: ParamSpec) -> Any:
    bounds = {k: v for k, v in (("ge", p.min), ("le", p.max)) if v is not None}
    if p.kind == "float":
        return Annotated[float, Field(allow_inf_nan=False, **bounds)]
    if p.kind in ("int", "seed"):
        return Annotated[int, Field(**bounds)] if p.kind == "int" else \
            Annotated[int, Field(ge=0, le=SEED_MAX)]
    if p.kind == "bool":
        return bool
    if p.kind == "enum":
        return Literal[tuple(p.choices)]  # type: ignore[valid-type]
    if p.kind in ("color", "vector"):
        return Triple | Number
    if p.kind == "string":
        return str
    if p.kind == "file":  # a data: URI or a path relative to the graph's folder
        return Annotated[str, Field(json_schema_extra={"x-texgraph-kind": "file"})]
    if p.kind == "stops":
        return Annotated[list[tuple[Annotated[float, Field(ge=0, le=1)], Triple]],
                         Field(min_length=1)]
    if p.kind == "stack":
        return list[_entry_model(owner, p)]  # type: ignore[misc]
    raise ValueError(p.kind)


@lru_cache(maxsize=1)
def node_models() -> dict[str, type[BaseModel]]:
    models = {}
    for name, spec in sorted(REGISTRY.items()):
        cname = "".join(w.capitalize() for w in name.split("_"))
        params = create_model(
            f"{cname}Params", __config__=ConfigDict(extra="forbid"),
            **{p.name: (_param_type(name, p), Field(p.default, description=p.doc
                                                  + (f" [{p.unit}]" if p.unit else "")))
               for p in spec.params})
        inputs = create_model(
            f"{cname}Inputs", __config__=ConfigDict(extra="forbid"),
            **{i.name: (_input_type(i.socket), Field(None, description=i.doc))
               for i in spec.inputs})
        models[name] = create_model(
            f"{cname}Node", __config__=ConfigDict(extra="forbid"),
            __doc__=spec.doc,
            type=(Literal[name], ...),  # type: ignore[valid-type]
            params=(params, Field(default_factory=params)),
            inputs=(inputs, Field(default_factory=inputs)),
            doc=(str, ""), label=(str, ""))
    return models


@lru_cache(maxsize=1)
def graph_model() -> type[BaseModel]:
    union = Annotated[Union[tuple(node_models().values())],  # noqa: UP007
                      Field(discriminator="type")]
    channel_fields = {}
    for ch in CHANNELS.values():
        channel_fields[ch.name] = (_input_type(ch.socket) | None,
                                   Field(None, description=ch.doc))
    outputs = create_model("Outputs", __config__=ConfigDict(extra="forbid"), **channel_fields)
    return create_model(
        "TexGraph", __config__=ConfigDict(extra="forbid"),
        __doc__="A texgraph/1 material graph.",
        texgraph=(Literal[1], Field(..., description="format version")),
        name=(str, "untitled"), description=(str, ""),
        nodes=(dict[Annotated[str, Field(pattern=ID_PATTERN.pattern)], union], {}),
        outputs=(outputs, Field(default_factory=outputs)),
        ui=(dict[str, Any], Field(default_factory=dict, description=(
            "editor-only data, ignored by evaluation and the cache: node positions "
            "ui.nodes.<id>.x / .y (numbers, canvas units) and whatever else an editor keeps"))))


@lru_cache(maxsize=1)
def graph_json_schema() -> dict[str, Any]:
    """The texgraph/1 JSON Schema, built once: the dict is shared, do not modify it."""
    schema = graph_model().model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["$id"] = "https://texgraph.dev/schema/texgraph-1.json"
    return schema
