"""One test per class of graph error, asserting what the message names."""

import json

import pytest

import texgraph
from texgraph.core.errors import GraphError
from texgraph.core.graph import find_cycle


def g(nodes, outputs=None, **top):
    d = {"texgraph": 1, "nodes": nodes, "outputs": outputs or {}}
    d.update(top)
    return d


def problems(data):
    with pytest.raises(GraphError) as e:
        texgraph.load(data)
    return e.value.problems, str(e.value)


def test_valid_graph_loads_and_round_trips(tmp_path):
    data = g({"r": {"type": "color_ramp", "inputs": {"t": "u.u"}}, "u": {"type": "uv"}},
             {"diffuse": "r", "specular": [0.3, 0.3, 0.3], "shininess": 40})
    graph = texgraph.load(data)
    assert graph.to_dict() == data
    path = tmp_path / "m.json"
    graph.save(path)
    assert json.loads(path.read_text()) == data
    assert texgraph.load(path).to_dict() == data


def test_unknown_type_names_node_and_suggests():
    ps, text = problems(g({"veins": {"type": "colour_ramp"}}))
    assert ps[0].node == "veins" and ps[0].field == "type"
    assert "unknown node type 'colour_ramp'" in text and "did you mean 'color_ramp'" in text


def test_misspelled_param_is_an_error_with_suggestion():
    ps, text = problems(g({"r": {"type": "remap", "params": {"gama": 2.0}}}))
    assert ps[0].node == "r" and ps[0].field == "params.gama"
    assert "unknown param" in text and "'gamma'" in text


def test_misspelled_input_is_an_error():
    ps, text = problems(g({"m": {"type": "mix", "inputs": {"factr": 0.5}}}))
    assert ps[0].field == "inputs.factr" and "'factor'" in text


def test_param_given_as_input_is_explained():
    ps, text = problems(g({"m": {"type": "math", "inputs": {"op": "add"}}}))
    assert "that is a param" in text


def test_out_of_range_param():
    ps, text = problems(g({"r": {"type": "remap", "params": {"gamma": 1000}}}))
    assert ps[0].field == "params.gamma" and "above the maximum 100" in text


def test_wrongly_typed_param():
    ps, text = problems(g({"r": {"type": "remap", "params": {"clamp": "yes"}}}))
    assert ps[0].field == "params.clamp" and "expected true or false" in text
    ps, text = problems(g({"m": {"type": "math", "params": {"op": "explode"}}}))
    assert "expected one of add, subtract" in text


def test_nan_and_inf_rejected_in_text_and_dicts():
    text = '{"texgraph": 1, "nodes": {"c": {"type": "constant", "params": {"value": NaN}}}}'
    with pytest.raises(GraphError, match="NaN is not allowed"):
        texgraph.load(text)
    ps, msg = problems(g({"c": {"type": "constant", "params": {"value": float("inf")}}}))
    assert (ps[0].node, ps[0].field) == ("c", "params.value") and "inf is not allowed" in msg
    ps, msg = problems(g({"m": {"type": "mix", "inputs": {"a": [0, float("nan"), 0]}}}))
    assert (ps[0].node, ps[0].field) == ("m", "inputs.a[1]") and "nan is not allowed" in msg
    ps, msg = problems(g({}, {"height": float("-inf")}))
    assert (ps[0].node, ps[0].field) == (None, "outputs.height")


def test_dangling_link():
    ps, text = problems(g({"m": {"type": "mix", "inputs": {"a": "nowhere"}}}))
    assert ps[0].node == "m" and ps[0].field == "inputs.a"
    assert "no node 'nowhere'" in text


def test_link_to_missing_output_lists_outputs():
    ps, text = problems(g({"u": {"type": "uv"}, "m": {"type": "math", "inputs": {"a": "u.w"}}}))
    assert ps[0].node == "m" and "has no output 'w'" in text and "outputs are u, v, uv" in text


def test_type_mismatch_without_conversion():
    ps, text = problems(g({"c": {"type": "constant"},
                           "t": {"type": "transform", "inputs": {"p": "c.color"}}}))
    assert ps[0].node == "t" and ps[0].field == "inputs.p"
    assert "type mismatch" in text and "color" in text and "vector" in text


def test_cycle_is_named():
    ps, text = problems(g({"a": {"type": "math", "inputs": {"a": "b"}},
                           "b": {"type": "math", "inputs": {"a": "c"}},
                           "c": {"type": "math", "inputs": {"a": "a"}}}))
    assert "cycle: a -> b -> c -> a" in text


def test_self_loop_cycle():
    ps, text = problems(g({"a": {"type": "math", "inputs": {"a": "a", "b": 1}}}))
    assert "cycle: a -> a" in text


def test_duplicate_ids_via_duplicate_json_keys():
    text = ('{"texgraph": 1, "nodes": {"a": {"type": "uv"}, "a": {"type": "time"}},'
            ' "outputs": {}}')
    with pytest.raises(GraphError, match="duplicate key 'a'"):
        texgraph.load(text)
    with pytest.raises(GraphError, match="duplicate key 'op'"):
        texgraph.load('{"texgraph": 1, "nodes": {"m": {"type": "math", "params": '
                      '{"op": "add", "op": "multiply"}}}}')


def test_unknown_channel():
    ps, text = problems(g({}, {"difuse": [1, 0, 0]}))
    assert ps[0].field == "outputs.difuse" and "did you mean 'diffuse'" in text


def test_unsupported_version_and_missing_version():
    ps, text = problems({"texgraph": 2, "nodes": {}})
    assert ps[0].field == "texgraph" and "unsupported format version 2" in text
    ps, text = problems({"nodes": {}})
    assert "missing format version" in text


def test_malformed_json():
    with pytest.raises(GraphError, match="malformed JSON"):
        texgraph.load('{"texgraph": 1, "nodes": {')


def test_text_fields_must_be_strings():
    ps, _ = problems(g({"u": {"type": "uv", "doc": 3}}, description=["x"]))
    assert {(p.node, p.field) for p in ps} == {("u", "doc"), (None, "description")}


@pytest.mark.parametrize("bad", ["a.b", "a\n", "1a", "-a", "a b", "", "x" * 65])
def test_invalid_node_id(bad):
    ps, text = problems(g({bad: {"type": "uv"}}))
    assert "invalid node id" in text and ps[0].node == bad


def test_bad_literal_shape():
    ps, text = problems(g({"m": {"type": "mix", "inputs": {"a": [1, 2]}}}))
    assert ps[0].field == "inputs.a" and "list of 3 numbers" in text


def test_channel_literal_type_checked():
    ps, text = problems(g({}, {"shininess": [1, 2, 3]}))
    assert ps[0].field == "outputs.shininess"


def test_layer_stack_entries_validated():
    ps, text = problems(g({"s": {"type": "layers", "params": {"layers": [
        {"input": "nope", "mode": "multiply"}, {"input": [1, 0, 0], "mode": "multipy"},
        {"mode": "screen"}, {"input": 0.5, "opacity": 2}]}}}))
    fields = {p.field for p in ps}
    assert {"params.layers[0].input", "params.layers[1].mode", "params.layers[2].input",
            "params.layers[3].opacity"} <= fields
    assert "did you mean 'multiply'" in text


def test_all_problems_reported_at_once():
    ps, _ = problems(g({"a": {"type": "nope"}, "b": {"type": "math", "params": {"x": 1}}},
                       {"diffuse": "zzz"}))
    assert {p.node for p in ps} == {"a", "b", None}


def test_find_cycle_doctest_examples():
    assert find_cycle({"a": ["b"], "b": ["a"]}) == ["a", "b", "a"]
    assert find_cycle({"a": ["b"], "b": []}) is None


def test_schema_is_generated_and_validates_graph():
    import jsonschema

    from texgraph.core.schema import graph_json_schema

    schema = graph_json_schema()
    data = g({"r": {"type": "color_ramp", "inputs": {"t": "u.u"},
                    "params": {"stops": [[0, [0, 0, 0]], [1, [1, 1, 1]]]}},
              "u": {"type": "uv"}}, {"diffuse": "r", "shininess": 30})
    jsonschema.validate(data, schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(g({"r": {"type": "remap", "params": {"gama": 1}}}), schema)
