"""jawgauge.validation: test material made apart from jawgauge.vision.render.

A second renderer (:mod:`.polyrender`: polygon rasterisation, a defocus PSF,
textured and cluttered scenes), a Cramér–Rao reference computed from its own
noise-free images (:mod:`.crb`), lossy round trips (:mod:`.lossy`), straight
edges in real photographs with a corner-line reference (:mod:`.chessboard`),
the rendered jaw over real photographs (:mod:`.composite`), and the benchmark's
conditions and scoring (:mod:`.conditions`, :mod:`.scoring`).

Nothing here imports :mod:`jawgauge.vision`: the material must not share a
method, or a mistake, with what it tests.
"""
