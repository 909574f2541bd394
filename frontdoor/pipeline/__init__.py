"""The pipeline steps: one module per command, each wiring the wings together.

The core (:mod:`jawgauge.recording`, :mod:`jawgauge.io`, :mod:`jawgauge.frames`,
:mod:`jawgauge.clock`, :mod:`jawgauge.rerun_log`) and the wings
(:mod:`jawgauge.vision`, :mod:`jawgauge.control`, :mod:`jawgauge.calibration`)
never import these modules; the CLI (:mod:`jawgauge.commands`) calls them and
only parses arguments and prints.

==========================  ======================================================
``pipeline.simulate``       control's plant + vision's synthetic camera → a recording
``pipeline.measure``        frames → vision's sub-pixel edge angles (``angles.csv``)
``pipeline.sync``           camera clock → drive clock (``jaw.csv``, ``sync.json``)
``pipeline.train``          recordings → labels, features, stage classifier
                            (``model.json``, ``report.json``)
``pipeline.evaluate``       plant → rendered frames → measured θa → per-cycle
                            error of each compensator (``cycles.csv``,
                            ``evaluation.json``)
``pipeline.diagnose``       a recording → the rigid baseline, its residuals and
                            the missing effect (``diagnosis.json``, plot, ``.rrd``)
``pipeline.track_markers``  frames → ArUco markers' poses (the trajectory CSV)
``pipeline.arm``            seed 001's arm rig: rendered poses → every joint angle
                            (the poses table)
``pipeline.identify``       a poses table → the wire model (PSO, LM), its rank and
                            diagnosis (``identification.json``, ``diagnosis.json``)
``pipeline.repeatability``  a trajectory → stops → targets → ISO 9283 RP, AP
                            (``repeatability.json``, tables, plot)
``pipeline.filter_tremor``  a CSV → the tremor band-stop (or canceller) on every
                            column
``pipeline.demo``           simulate … diagnose on the built-in sample
``pipeline.batch``          one of the steps over many inputs on Dask distributed
                            (``batch.csv``, ``summary.json``, one output per input)
==========================  ======================================================

:mod:`jawgauge.pipeline.figures` is the report figures' plumbing (a headless
pyplot, a figure as PNG bytes), shared by the steps' plots.
"""
