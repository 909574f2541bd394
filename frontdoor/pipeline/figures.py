"""The report figures' plumbing: a headless pyplot and a figure as PNG bytes.

Examples
--------
>>> plt = pyplot()
>>> fig, ax = plt.subplots()
>>> png_bytes(fig)[:8]
b'\\x89PNG\\r\\n\\x1a\\n'
"""

from __future__ import annotations

import io

__all__ = ["pyplot", "png_bytes"]


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (reports are written, never shown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_bytes(fig, *, dpi: int = 110) -> bytes:
    """The figure laid out tight and rendered as PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()
