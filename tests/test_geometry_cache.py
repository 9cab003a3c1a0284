"""The geometry pass cache (texgraph.renderer.geometry.CACHE's class): byte-bounded, and a
camera orbit keeps only the last few cameras of one geometry and size."""

import numpy as np

from texgraph.renderer import load_scene
from texgraph.renderer.geometry import _LRU, geometry_family, geometry_key


def _orbit_cameras(scene, k):
    out = []
    for i in range(k):
        a = 0.05 * (i + 1)
        x, y, z = scene.camera.position if scene.camera.position else (0.0, 0.0, 3.0)
        pos = (np.cos(a) * x + np.sin(a) * z, y, -np.sin(a) * x + np.cos(a) * z)
        out.append(scene.camera.model_copy(update={"position": tuple(float(v) for v in pos)}))
    return out


def test_an_orbit_keeps_the_last_versions_of_one_geometry():
    scene = load_scene(None)
    lru = _LRU(versions=3)
    cams = _orbit_cameras(scene, 6)
    passes = [lru.get(scene.geometry, c, 48, 32)[0] for c in cams]
    keys = [geometry_key(scene.geometry, c, 48, 32) for c in cams]
    assert len({p.ctx.family for p in passes}) == 1
    assert passes[0].ctx.family == geometry_family(scene.geometry, 48, 32)
    assert list(lru._items) == keys[-3:]  # the three newest cameras
    assert lru.get(scene.geometry, cams[-1], 48, 32)[1] is True  # a hit
    assert lru.get(scene.geometry, cams[0], 48, 32)[1] is False  # rebuilt
    # another size is another family: the orbit above does not evict it
    other, _ = lru.get(scene.geometry, cams[0], 24, 16)
    for c in cams[1:4]:
        lru.get(scene.geometry, c, 48, 32)
    assert lru.get(scene.geometry, cams[0], 24, 16) == (other, True)


def test_pass_bytes_count_the_built_differential_stacks():
    scene = load_scene(None)
    gp = _LRU().get(scene.geometry, scene.camera, 40, 40)[0]
    before = gp.nbytes
    stack = gp.stack(0.0)
    fields = ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv")
    stack_bytes = sum(getattr(stack, f).nbytes for f in fields)
    assert gp.nbytes == before + stack_bytes  # the tail is a view of the stack: counted once
    assert all(np.shares_memory(getattr(stack.tail, f), getattr(stack, f)) for f in fields)
    assert stack.tail.family == stack.head.family + "+d(0.0)tail"


def _arrays(gp):
    c = gp.ctx
    return {"pix2pt": gp.pix2pt, "normal": gp.normal, "side": gp.side, "tangent": gp.tangent,
            "bitangent": gp.bitangent, "view": gp.view, "position": gp.position,
            "len_u": gp.len_u, "len_v": gp.len_v, "prim": gp.prim, "uv": c.uv, "p": c.p,
            "duv_dx": c.duv_dx, "duv_dy": c.duv_dy, "dp_width": c.dp_width, "dpdu": c.dpdu,
            "dpdv": c.dpdv}


def _data(a):
    return a.__array_interface__["data"][0]


def test_pass_memory_is_reused_only_once_nothing_references_it(monkeypatch):
    """An analytic pass's arrays are views of one block (renderer/passmemory.py): a pass
    built while another lives never shares its memory nor changes it; once the older pass
    is gone its block serves the next one, whose values are those of a pass built in new
    memory; a view still held (here of uv) keeps a block from being handed out."""
    from texgraph.renderer import geometry, passmemory

    monkeypatch.setattr(geometry, "BLOCKS", passmemory.Blocks())
    scene = load_scene({"geometry": "plane"})
    cams = _orbit_cameras(scene, 4)

    def build(cam):
        return geometry.build_pass(scene.geometry, cam, 64, 48)

    a = build(cams[0])
    kept = {k: v.copy() for k, v in _arrays(a).items()}
    where = _data(a.normal)
    b = build(cams[1])
    for k, v in _arrays(b).items():
        assert not np.shares_memory(v, _arrays(a)[k]) and not np.shares_memory(v, a.normal), k
    for k, v in _arrays(a).items():
        np.testing.assert_array_equal(v, kept[k])  # untouched by b
    del a, v  # the loop variable held one of a's arrays
    c = build(cams[2])
    assert _data(c.normal) == where  # a's block, reused
    monkeypatch.setattr(geometry, "BLOCKS", passmemory.Blocks(keep=0))
    fresh = build(cams[2])
    for k, v in _arrays(c).items():
        np.testing.assert_array_equal(v, _arrays(fresh)[k])  # bit for bit, k
    monkeypatch.setattr(geometry, "BLOCKS", geometry.BLOCKS.__class__())
    held = geometry.BLOCKS
    d = build(cams[3])
    uv0 = d.ctx.uv[:, 0]
    del d
    e = build(cams[0])
    assert not np.shares_memory(e.normal, uv0)  # d's block is still referenced
    assert len(held._held) == 2


def test_an_orbit_reuses_the_memory_of_the_passes_the_cache_lets_go():
    """With the pass cache keeping its last versions of an orbit alive, the block of the
    pass it evicts is handed to a later frame: a long orbit cycles through a bounded set
    of blocks instead of new memory every frame."""
    from texgraph.renderer import geometry

    scene = load_scene({"geometry": "plane"})
    lru = _LRU(versions=4)
    blocks = geometry.Blocks(keep=lru.versions + 2)
    old = geometry.BLOCKS
    geometry.BLOCKS = blocks
    try:
        where = set()
        for cam in _orbit_cameras(scene, 16):
            gp, _ = lru.get(scene.geometry, cam, 64, 48)
            where.add(gp.normal.base.__array_interface__["data"][0])  # the block
            del gp
    finally:
        geometry.BLOCKS = old
    assert len(where) <= lru.versions + 2, len(where)
