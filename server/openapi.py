"""The OpenAPI document: FastAPI's, plus the schemas of the bodies the handlers parse
themselves (BakeRequest, RenderRequest) and of the graph and scene they carry."""

from __future__ import annotations

import typing
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel, BeforeValidator
from pydantic_core import PydanticUndefined

from .models import BakeRequest, ExportRequest, RenderRequest


def _resolve_components(node: Any) -> Any:
    """``{"x-component": name}`` placeholders (server.models) -> ``$ref`` to the component."""
    if isinstance(node, dict):
        if set(node) == {"x-component"}:
            return {"$ref": f"#/components/schemas/{node['x-component']}"}
        return {k: _resolve_components(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_resolve_components(v) for v in node]
    return node


def _component_schemas() -> dict[str, Any]:
    """Schemas the handlers validate themselves (request bodies, graph, scene), in the
    ``#/components/schemas`` namespace."""
    from texgraph.core.schema import graph_model
    from texgraph.renderer.scene import Scene

    out: dict[str, Any] = {}
    models = [("BakeRequest", BakeRequest), ("RenderRequest", RenderRequest),
              ("ExportRequest", ExportRequest),
              ("TexGraph", graph_model()), ("Scene", Scene)]
    for name, model in models:
        schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
        if name == "Scene":
            schema = _publish_grey_inputs(schema, model)
        for key, sub in schema.pop("$defs", {}).items():
            if key in out and out[key] != sub:
                raise RuntimeError(f"OpenAPI schema name clash: {key}")
            out[key] = sub
        schema.pop("$schema", None)
        out[name] = schema
    return _resolve_components(out)


def openapi_builder(app: FastAPI):
    def build() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = get_openapi(title=app.title, version=app.version,
                               description=app.description, routes=app.routes)
            schemas = spec.setdefault("components", {}).setdefault("schemas", {})
            for key, sub in _component_schemas().items():
                if key in schemas and schemas[key] != sub:
                    raise RuntimeError(f"OpenAPI schema name clash: {key}")
                schemas[key] = sub
            app.openapi_schema = spec
        return app.openapi_schema

    return build


def _accepts_number(annotation: Any, metadata: list) -> bool:
    """Whether a field has a before-validator that turns a single number into a triple (the
    scene's "a number means grey" colours), found by calling the validator."""
    found = list(metadata)
    stack = [annotation]
    while stack:
        a = stack.pop()
        found.extend(getattr(a, "__metadata__", ()))
        stack.extend(typing.get_args(a))
    for m in found:
        if isinstance(m, BeforeValidator) and m.json_schema_input_type is PydanticUndefined:
            try:
                if m.func(0.5) == (0.5, 0.5, 0.5):
                    return True
            except Exception:  # noqa: BLE001  (a validator that refuses numbers)
                continue
    return False


def _models(root: type[BaseModel]) -> list[type[BaseModel]]:
    out, stack = [], [root]
    while stack:
        m = stack.pop()
        if m in out:
            continue
        out.append(m)
        for fi in m.model_fields.values():
            args = [fi.annotation]
            while args:
                a = args.pop()
                if isinstance(a, type) and issubclass(a, BaseModel):
                    stack.append(a)
                args.extend(typing.get_args(a))
    return out


def _publish_grey_inputs(schema: dict, root: type[BaseModel]) -> dict:
    """Scene colours accept a single number (grey) through a before-validator that pydantic
    leaves out of the JSON Schema; publish ``number | [r, g, b]`` so clients (and
    schemathesis) know. No-op for validators that declare json_schema_input_type."""
    defs = schema.get("$defs", {})
    for model in _models(root):
        target = schema if model is root else defs.get(model.__name__)
        if target is None:
            continue
        props = target.get("properties", {})
        for name, fi in model.model_fields.items():
            if name in props and _accepts_number(fi.annotation, fi.metadata):
                props[name] = _with_number(props[name])
    return schema


def _with_number(prop: dict) -> dict:
    def widen(s: dict) -> list[dict]:
        items = s.get("prefixItems")
        if s.get("type") == "array" and items:
            return [dict(items[0]), s]
        return [s]

    if "anyOf" in prop:
        prop = dict(prop)
        prop["anyOf"] = [w for s in prop["anyOf"] for w in widen(s)]
        return prop
    keep = {k: prop[k] for k in ("default", "title", "description") if k in prop}
    body = {k: v for k, v in prop.items() if k not in keep}
    return {"anyOf": widen(body), **keep}
