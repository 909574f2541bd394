"""jawgauge: a camera as a ground-truth angle sensor for cable-driven surgical instruments.

The core package holds what every wing shares: the recording model and its
loader (:mod:`jawgauge.recording`), whole-or-nothing I/O (:mod:`jawgauge.io`),
the Rerun logging, and the front door (CLI and pipeline). The wings are
:mod:`jawgauge.vision`, :mod:`jawgauge.control` and :mod:`jawgauge.calibration`.
"""

__version__ = "0.1.0"
