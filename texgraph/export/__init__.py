"""Materials that leave texgraph: glTF 2.0 (``gltf``), MaterialX (``mtlx``) and engine-ready
texture sets (``textures``), all from the PBR maps of ``pbr.pbr_maps`` (docs/export.md)."""
