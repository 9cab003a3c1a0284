"""Images: loading and caching sources (imageio), PNG/JPEG codecs and sRGB (imagecodec),
16-bit PNG (png16) and environment-map lookups (envmap). Sampling and MIP maps are numba
kernels in texgraph.kernels.sample / texgraph.kernels.mipmap.
"""
