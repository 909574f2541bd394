"""Importers: real bench data → ``jawgauge-recording/1`` folders.

One module per source format, each with one ``import_<format>(source, out_dir)``
that writes a whole recording folder (or nothing) and returns an
:class:`ImportResult`; ``jawgauge import <format> FILE OUT`` is the command.

* :mod:`.mrd` — the MRD lab's da Vinci tool bench files (``XY.TXT``).
* :mod:`.emps` — the EMPS benchmark's ``DATA_EMPS.mat``.
"""

from .emps import import_emps
from .mrd import import_mrd
from .result import Glitch, ImportResult

__all__ = ["Glitch", "ImportResult", "import_emps", "import_mrd"]
